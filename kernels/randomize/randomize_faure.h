/* randomize_faure.h: every digit d of base b replaced by sigma_b(d), Faure's (1992)
 * deterministic permutation (scramble.h), the same for every digit position and every
 * trial: a structural, not a random, choice (digits; halton, hammersley). The contract:
 * randomize.h. */
#ifndef MCQ_RAND_HEADER_FAURE_H
#define MCQ_RAND_HEADER_FAURE_H
#include "randomize.h"
#include "scramble.h"

#define MCQ_RAND_RANDOM 0

/* unit */
inline double mcq_rand_unit_key(const mcq_ctx *ctx, uint j, uint tag) { return 0.0; }
MCQ_INLINE mcq_real mcq_rand_unit(mcq_real x, double key) { return x; }

/* digits: sigma_b(0) = 0 */
#define MCQ_RAND_DIGITS MCQ_DIGITS_MAPPED
#define MCQ_RAND_DIGIT_IDENTITY 0
inline ulong mcq_rand_digits_seed(const mcq_ctx *ctx, uint j) { return 0UL; }
#define mcq_rand_digit(d, b, seed, k) mcq_faure_perm((d), (b))
#define mcq_rand_digit_scalar(d, b, seed, k) mcq_faure_perm_scalar((d), (b))
#define mcq_rand_radical_inverse(i, b, seed) mcq_radical_inverse((i), (b))
#endif
