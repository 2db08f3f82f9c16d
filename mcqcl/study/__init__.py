"""The study file: its schema, validation and plan (config), the limits checked
from the plan and the --dry-run preview."""
