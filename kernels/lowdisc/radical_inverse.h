/* radical_inverse.h: radical inverses of an index in the prime bases, shared by the
 * Halton and Hammersley samplers. Coordinate j of this engine ("Halton dimension j") is the
 * radical inverse of i in base MCQ_HALTON_BASE(j), its digits changed by the program's
 * randomization through the digits hooks (randomize.h): mapped (none, shift, faure: one
 * map sigma_b with sigma_b(0) = 0), permuted (permute_digits: a permutation per
 * position) or nested (owen), then the unit hook (shift: a Cranley-Patterson rotation).
 * The unrandomized arithmetic is scipy.stats.qmc.Halton's, operation for operation
 * (digit times b^-k with b^-k built by repeated division), so points equal it bit for bit.
 * Bases: ctx->table holds the primes; a build for fixed MCQ_D may define
 * MCQ_HALTON_BASES so the divisions are by constants (the estimator's stream needs it).
 *
 * The estimator's streams (below: one for the mapped and permuted digits, one for the
 * nested) give the same numbers as the direct formulas with less work per point: see their
 * comments. They serve MCQ_HALTON_D Halton dimensions (default MCQ_D) and write them to
 * x[MCQ_HALTON_X0 ...] (default 0), so a sampler may put other coordinates in front
 * (Hammersley's i / N).
 */
#ifndef MCQ_RADICAL_INVERSE_H
#define MCQ_RADICAL_INVERSE_H
#include "mcq_common.h"
#ifndef MCQ_RAND_RANDOM
#error "radical_inverse.h: include the variant's randomize_<name>.h first (mcqcl.codegen does)"
#endif

/* Products and sums round separately, as in scipy (and a stream must match the direct
 * formula bit for bit). */
#pragma OPENCL FP_CONTRACT OFF

#ifdef MCQ_HALTON_BASES
__constant uint mcq_halton_bases[] = { MCQ_HALTON_BASES };
#define MCQ_HALTON_BASE(j, ctx) mcq_halton_bases[(j)]
#else
#define MCQ_HALTON_BASE(j, ctx) ((uint)(ctx)->table[(j)])
#endif

#if defined(MCQ_D) && !defined(MCQ_HALTON_D)
#define MCQ_HALTON_D MCQ_D
#endif
#ifndef MCQ_HALTON_X0
#define MCQ_HALTON_X0 0
#endif

/* Digits of a 64-bit index in base 2 (the most of any base). */
#define MCQ_HALTON_MAX_DIGITS 64

typedef union { mcq_real v; double s[MCQ_W]; } mcq_real_lanes;
typedef union { mcq_uint v; uint s[MCQ_W]; } mcq_uint_lanes;
typedef union { mcq_ulong v; ulong s[MCQ_W]; } mcq_ulong_lanes;

#if MCQ_RAND_DIGITS == MCQ_DIGITS_MAPPED
/* The mapped digits' map (the same at every position). */
#define MCQ_HALTON_DIGIT(d, b) mcq_rand_digit((d), (b), 0UL, 0u)

/* ---- direct formulas: a coordinate from the digits of i ------------------------------- */
/* scipy's loop: x += r * b2r; b2r /= base, least significant digit of i first; once every
 * lane's quotient is zero the remaining digits would add exact zeros (sigma_b(0) = 0 for
 * Faure's too). While every lane's index is below 2^32 the same loop runs in 32-bit
 * arithmetic, whose division by a constant base vectorizes (64-bit division does not). */
MCQ_INLINE mcq_real mcq_radical_inverse(mcq_ulong i, uint base)
{
    mcq_real x = (mcq_real)0.0;
    double b2r = 1.0 / (double)base;
    if (!MCQ_ANY((i >> 32) != (mcq_ulong)0)) {
        mcq_uint q = mcq_convert_uint(i);
        while (MCQ_ANY(q != (mcq_uint)0)) {
            const mcq_real t = mcq_convert_real_uint(MCQ_HALTON_DIGIT(q % base, base)) * b2r;
            x += t;
            b2r /= (double)base;
            q /= base;
        }
    } else {
        mcq_ulong q = i;
        while (MCQ_ANY(q != (mcq_ulong)0)) {
            const mcq_uint r = mcq_convert_uint(q % (ulong)base);
            const mcq_real t = mcq_convert_real_uint(MCQ_HALTON_DIGIT(r, base)) * b2r;
            x += t;
            b2r /= (double)base;
            q /= (ulong)base;
        }
    }
    return mcq_clamp_unit(x);
}

#endif

/* The rotation of dimension j (the unit hook's parameter, tag 5). */
inline double mcq_halton_shift(const mcq_ctx *ctx, uint j) { return mcq_rand_unit_key(ctx, j, 5u); }

/* Halton dimension j before a shift: the build's digit randomization. */
MCQ_INLINE mcq_real mcq_halton_digits_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_rand_radical_inverse(i, MCQ_HALTON_BASE(j, ctx), mcq_rand_digits_seed(ctx, j));
}

/* Halton dimension j, randomized. */
MCQ_INLINE mcq_real mcq_halton_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_rand_unit(mcq_halton_digits_coord(i, j, ctx), mcq_halton_shift(ctx, j));
}

#if defined(MCQ_HALTON_D) && defined(MCQ_HALTON_BASES) && MCQ_HALTON_D >= 1 && MCQ_HALTON_D <= 64
#define MCQ_HALTON_STREAM 1
#if MCQ_RAND_DIGITS != MCQ_DIGITS_NESTED
/* ---- the estimator's stream ---------------------------------------------------------
 * Lane l walks i = i0_l + k. Split i's base-b digits into the low L (i mod b^L) and the
 * high ones. The low part of lane l at step k is (c_l + k) mod b^L with c_l = i0_l mod
 * b^L, so anything that depends on the low digits only has period b^L in k and can be
 * tabulated once per work-item by phase v = k mod b^L, every lane in one vector: a step
 * reads one vector, the same address for every lane. The high digits change when a lane's
 * low part wraps, once in b^L steps per lane; those carries are scalar updates.
 *  - none (and shift, faure): x = (...((P(low) + t_L) + t_{L+1}) + ...) in scipy's
 *    order, P the sum of the low terms, tabulated; the high terms t_m (m >= L) are kept
 *    per lane. faure maps each digit by sigma_b first (sigma_b(0) = 0, so the sum stays
 *    that of the index's own digits); shift rotates the result.
 *  - permute_digits: x = T_0 + (T_1 + (... + (T_{L-1} + S))), T_m tabulated by the
 *    phase mod b^(m+1), S the inner sum of the high and the constant digits, per lane.
 * Base 2 needs no tables: its terms are exact binary digits, so x is the bit-reversed
 * index (unscrambled, and faure, whose sigma_2 is the identity: exactly scipy's value
 * while i < 2^53; beyond, the direct formula) or that with digits flipped.
 * owen has a stream of its own (after this one): its digit permutations depend on
 * every digit of i below them.
 * A base whose smallest table does not fit (b > MCQ_HALTON_TAB) uses the direct formula.
 * Every number is the direct formula's: the same products, added in the same order. */
#define MCQ_HALTON_PERMUTED (MCQ_RAND_DIGITS == MCQ_DIGITS_PERMUTED)

/* Table entries per dimension: at most 512 vectors, MCQ_HALTON_TAB_BYTES per work-item
 * in all. Larger tables mean more low digits L: fewer high terms to add per point (none,
 * faure, shift) and fewer carries, whose per-lane updates cost ~15 cycles each. Measured
 * at d = 8 (Genz Gaussian, 16 lanes, CPU time per sample): 128 KiB 5.9 (permute_digits)
 * and 5.5 (none), 256 KiB 5.3 / 4.9, 512 KiB 4.8 / 4.3, 1 MiB 5.2 / 4.6 ns (the tables
 * outgrow the cache). */
#ifndef MCQ_HALTON_TAB_BYTES
#define MCQ_HALTON_TAB_BYTES (512 * 1024)
#endif
#define MCQ_HALTON_TAB_FIT (MCQ_HALTON_TAB_BYTES / (MCQ_HALTON_D * MCQ_W * 8))
#define MCQ_HALTON_TAB (MCQ_HALTON_TAB_FIT < 512 ? MCQ_HALTON_TAB_FIT : 512)
#define MCQ_HALTON_LOW_MAX 9   /* b^L <= 512 */
#define MCQ_HALTON_HI 40       /* high digits: base 3 has 41 digits below 2^64, L >= 1 */

/* Whether base b may get no table (L = 0, see mcq_halton_begin_dim): a compile-time
 * bound, so that the direct formula is compiled only into the dimensions that may need it
 * (base 2 unscrambled beyond 2^53; a permuted base whose high terms may not fit, with at
 * most 53 digits). */
#define MCQ_HALTON_MAY_BE_DIRECT(b)                                                      \
    (MCQ_HALTON_PERMUTED ? ((b) > MCQ_HALTON_TAB || 53u * (b) > (MCQ_HALTON_TAB - (b)) * MCQ_W) \
                         : ((b) == 2 || (b) > MCQ_HALTON_TAB))

/* The permuted digits' phase counters, sixteen to a vector: one step advances them all. */
#define MCQ_HALTON_PC ((MCQ_HALTON_D * MCQ_HALTON_LOW_MAX + 15) / 16)
typedef union { uint16 v; uint s[16]; } mcq_halton_counters;

typedef struct {
    uint L[MCQ_HALTON_D];          /* low digits tabulated; 0: base 2's or the direct formula */
    uint nhi[MCQ_HALTON_D];        /* high digits kept per lane */
    uint bl[MCQ_HALTON_D];         /* b^L */
    uint v[MCQ_HALTON_D];          /* phase k mod b^L */
    ushort ev[MCQ_HALTON_D][MCQ_HALTON_TAB];      /* bit l: lane l's low part wraps at this phase */
    mcq_real tab[MCQ_HALTON_D][MCQ_HALTON_TAB];
    mcq_real_lanes hi_t[MCQ_HALTON_D][MCQ_HALTON_HI];  /* term of high digit L + m */
    ushort hd[MCQ_HALTON_D][MCQ_W][MCQ_HALTON_HI];     /* high digit L + m of each lane */
    double f[MCQ_HALTON_D][MCQ_HALTON_HI];             /* b^-(L + m + 1) */
    /* permuted digits */
    mcq_halton_counters pa[MCQ_HALTON_PC];        /* where low digit m's table is read: */
    mcq_halton_counters pst[MCQ_HALTON_PC];       /* po + (phase k mod b^(m+1)), all the */
    mcq_halton_counters pend[MCQ_HALTON_PC];      /* dimensions' in vectors, from pst to pend */
    uint pc0[MCQ_HALTON_D];                       /* dimension j's first counter */
    uint npc;                                     /* counters in use */
    uint pn[MCQ_HALTON_D][MCQ_HALTON_LOW_MAX];    /* b^(m+1) */
    uint po[MCQ_HALTON_D][MCQ_HALTON_LOW_MAX];    /* where that table starts in tab */
    uint hoff[MCQ_HALTON_D];                      /* tab[j] as doubles: permuted high terms */
    mcq_real_lanes s_hi[MCQ_HALTON_D];            /* the inner sum S */
    double tail[MCQ_HALTON_D];                    /* its digits above every index: zeros, permuted */
    ulong perm_seed[MCQ_HALTON_D];
    mcq_ulong flip2;                       /* base 2: the permuted zero digits, as bits */
    /* mapped digits */
    double shift[MCQ_HALTON_D];   /* the unit hook's parameter, after the digits */
    ushort sigma[MCQ_HALTON_D][MCQ_HALTON_TAB];   /* the map of the base (not the identity) */
    bool exact2;            /* unscrambled base 2 by bit reversal: every index < 2^53 */
} mcq_halton_stream;

/* The map of mapped digits, tabulated for the stream (b <= MCQ_HALTON_TAB wherever
 * L >= 1). */
#define MCQ_HALTON_STREAM_DIGIT(s, j, d) (MCQ_RAND_DIGIT_IDENTITY ? (d) : (uint)(s)->sigma[j][d])

/* The term of high digit L + m of dimension j with value d. */
inline double mcq_halton_hi_term(const mcq_halton_stream *s, uint j, uint m, uint d, uint b)
{
    if (MCQ_HALTON_PERMUTED) {
        /* Tabulated behind the phase tables: a carry must not hash. */
        return ((const double *)s->tab[j])[s->hoff[j] + m * b + d];
    }
    const double t = (double)MCQ_HALTON_STREAM_DIGIT(s, j, d) * s->f[j][m];
    return t;
}

/* permuted: the inner sum S = P_0 of lane l, P_m = T_{L+m}(d_m) + P_{m+1} and P_nhi the
 * tail, with hi_t[j][m] holding P_m. After digits 0 .. w changed, P_w .. P_0 are summed
 * again (the levels above are the same numbers): the inner sum's additions, in its order,
 * one or two per carry rather than nhi. */
inline void mcq_halton_inner_sum(mcq_halton_stream *s, uint j, uint l, uint w, uint b)
{
    const uint nhi = s->nhi[j];
    double x = s->tail[j];
    if (nhi != 0) {
        if (w + 1 < nhi) x = s->hi_t[j][w + 1].s[l];
        for (uint m = (w < nhi ? w : nhi - 1) + 1; m-- > 0;) {
            x = ((const double *)s->tab[j])[s->hoff[j] + m * b + s->hd[j][l][m]] + x;
            s->hi_t[j][m].s[l] = x;
        }
    }
    s->s_hi[j].s[l] = x;
}

/* Table of n vectors from a table q of one period: lane l reads q from offset c[l] on. */
inline void mcq_halton_rotate(mcq_real_lanes *tab, const double *q, uint n, const uint *c)
{
    for (uint l = 0; l < MCQ_W; ++l) {
        const uint c0 = c[l] % n;
        for (uint u = 0; u < n - c0; ++u) tab[u].s[l] = q[c0 + u];
        for (uint u = n - c0; u < n; ++u) tab[u].s[l] = q[u - (n - c0)];
    }
}

inline void mcq_halton_begin_dim(mcq_halton_stream *s, uint j, const mcq_ulong_lanes *start,
                                 ulong last, const mcq_ctx *ctx)
{
    const uint b = MCQ_HALTON_BASE(j, ctx);
    s->L[j] = 0;
    s->shift[j] = mcq_halton_shift(ctx, j);
    const ulong perm_seed = mcq_rand_digits_seed(ctx, j);
    s->perm_seed[j] = perm_seed;
    if (b == 2) {
        if (MCQ_HALTON_PERMUTED) {
            /* A permutation of {0, 1} flips or keeps a digit: perm_k(d) = d ^ perm_k(0). */
            ulong flip = 0;
            for (uint k = 0; k < mcq_halton_digit_count(2); ++k)
                flip |= (ulong)mcq_rand_digit_scalar(0u, 2u, perm_seed, k) << (63 - k);
            s->flip2 = (mcq_ulong)flip;
        }
        return;   /* mapped: bit reversal, or the direct formula beyond 2^53 */
    }
    /* The low digits: the largest table that fits (permuted: all L tables together). */
    uint L = 0, bl = 1, used = 0;
    while (L < MCQ_HALTON_LOW_MAX) {
        const uint next = bl * b;
        if (MCQ_HALTON_PERMUTED) {
            if (used + next > MCQ_HALTON_TAB) break;
            s->po[j][L] = used;
            s->pn[j][L] = next;
            used += next;
        } else if (next > MCQ_HALTON_TAB) {
            break;
        }
        bl = next;
        ++L;
    }
    uint digits = 0;                       /* of the largest index of the work-item */
    for (ulong q = last; q != 0; q /= b) ++digits;
    const uint count = mcq_halton_digit_count(b);
    uint top, nf;                          /* digits summed per lane; b^-k computed */
    if (MCQ_HALTON_PERMUTED) {
        /* The permuted terms of the high digits, b per digit, go behind the phase tables:
         * drop low digits until they fit. */
        for (;; --L) {
            top = digits > L ? digits : L;
            if (top > count) top = count;
            if (L == 0 || (top - L) * b <= (MCQ_HALTON_TAB - s->po[j][L - 1] - s->pn[j][L - 1]) * MCQ_W)
                break;
            bl /= b;
        }
        if (L == 0) return;
        s->hoff[j] = (s->po[j][L - 1] + s->pn[j][L - 1]) * MCQ_W;
        s->pc0[j] = s->npc;
        for (uint m = 0; m < L; ++m, ++s->npc) {
            ((uint *)s->pa)[s->npc] = ((uint *)s->pst)[s->npc] = s->po[j][m];
            ((uint *)s->pend)[s->npc] = s->po[j][m] + s->pn[j][m];
        }
        nf = count;
    } else {
        if (L == 0) return;
        top = digits > L ? digits : L;     /* digits summed: those of any index here */
        nf = top;
    }
    s->L[j] = L;
#if !MCQ_HALTON_PERMUTED && !MCQ_RAND_DIGIT_IDENTITY  /* (not an if: clang warns on a constant) */
    for (uint d = 0; d < b; ++d) s->sigma[j][d] = (ushort)mcq_rand_digit_scalar(d, b, 0UL, 0u);
#endif
    s->bl[j] = bl;
    s->v[j] = 0;
    s->nhi[j] = top - L;
    double f[MCQ_HALTON_MAX_DIGITS];       /* b^-(k+1), by scipy's repeated division */
    double b2r = 1.0 / (double)b;
    for (uint k = 0; k < nf; ++k) { f[k] = b2r; b2r /= (double)b; }
    for (uint m = 0; m < top - L; ++m) s->f[j][m] = f[L + m];
    if (MCQ_HALTON_PERMUTED) {
        double tail = 0.0;
        for (uint k = count; k-- > top;) {
            const double t = (double)mcq_rand_digit_scalar(0u, b, perm_seed, k) * f[k];
            tail = t + tail;
        }
        s->tail[j] = tail;
        for (uint m = 0; m < top - L; ++m) {
            for (uint d = 0; d < b; ++d) {
                const double t = (double)mcq_rand_digit_scalar(d, b, perm_seed, L + m) * f[L + m];
                ((double *)s->tab[j])[s->hoff[j] + m * b + d] = t;
            }
        }
    }
    uint c[MCQ_W];
    for (uint u = 0; u < bl; ++u) s->ev[j][u] = 0;
    for (uint l = 0; l < MCQ_W; ++l) {
        const ulong i = start->s[l];
        c[l] = (uint)(i % bl);
        s->ev[j][(bl - c[l]) % bl] |= (ushort)(1u << l);
        ulong h = i / bl;
        for (uint m = 0; m < top - L; ++m) {
            const uint d = (uint)(h % b);
            h /= b;
            s->hd[j][l][m] = (ushort)d;
            s->hi_t[j][m].s[l] = mcq_halton_hi_term(s, j, m, d, b);
        }
        if (MCQ_HALTON_PERMUTED) mcq_halton_inner_sum(s, j, l, top - L, b);
    }
    /* One period of the tabulated terms, by an odometer over the low digits. */
    double q[MCQ_HALTON_TAB];
    uint dg[MCQ_HALTON_LOW_MAX];
    mcq_real_lanes *tab = (mcq_real_lanes *)s->tab[j];
    if (MCQ_HALTON_PERMUTED) {
        for (uint m = 0; m < L; ++m) {
            /* T_m over its period b^(m+1): digit m of the phase, permuted. */
            const uint pn = s->pn[j][m], run = pn / b;
            for (uint d = 0; d < b; ++d) {
                const double t = (double)mcq_rand_digit_scalar(d, b, perm_seed, m) * f[m];
                for (uint r = 0; r < run; ++r) q[d * run + r] = t;
            }
            mcq_halton_rotate(tab + s->po[j][m], q, pn, c);
        }
        return;
    }
    for (uint m = 0; m < L; ++m) dg[m] = 0;
    for (uint r = 0; r < bl; ++r) {
        double x = 0.0;
        for (uint m = 0; m < L; ++m) {
            const double t = (double)MCQ_HALTON_STREAM_DIGIT(s, j, dg[m]) * f[m];
            x += t;
        }
        q[r] = x;
        for (uint m = 0; m < L && ++dg[m] == b; ++m) dg[m] = 0;
    }
    mcq_halton_rotate(tab, q, bl, c);
}

MCQ_INLINE void mcq_halton_stream_begin(mcq_halton_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    mcq_ulong_lanes start;
    start.v = i0;
    /* The largest index any lane reaches (the lanes walk consecutive blocks). */
    const ulong last = start.s[MCQ_W - 1] + (MCQ_BLOCK - 1);
    s->exact2 = last < (1UL << 53);
    s->npc = 0;
    for (uint c = 0; c < MCQ_HALTON_PC; ++c) s->pa[c].v = s->pst[c].v = s->pend[c].v = (uint16)0u;
    for (uint j = 0; j < MCQ_HALTON_D; ++j) mcq_halton_begin_dim(s, j, &start, last, ctx);
}

/* Lane l of dimension j: its low part wrapped, carry into the high digits. */
inline void mcq_halton_carry(mcq_halton_stream *s, uint j, uint l, uint b)
{
    uint m = 0;
    for (; m < s->nhi[j]; ++m) {
        uint d = s->hd[j][l][m] + 1u;
        const bool wrap = (d == b);
        if (wrap) d = 0;
        s->hd[j][l][m] = (ushort)d;
        if (!MCQ_HALTON_PERMUTED) s->hi_t[j][m].s[l] = mcq_halton_hi_term(s, j, m, d, b);
        if (!wrap) break;
    }
    if (MCQ_HALTON_PERMUTED) mcq_halton_inner_sum(s, j, l, m, b);
}

/* Move from local offset k_next - 1 to k_next. */
MCQ_INLINE void mcq_halton_stream_next(mcq_halton_stream *s, uint k_next, const mcq_ctx *ctx)
{
    if (MCQ_HALTON_PERMUTED) {
        for (uint c = 0; c < (s->npc + 15u) / 16u; ++c) {
            const uint16 a = s->pa[c].v + (uint16)1u;
            s->pa[c].v = a == s->pend[c].v ? s->pst[c].v : a;
        }
    }
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        if (s->L[j] == 0) continue;
        uint v = s->v[j] + 1;
        if (v == s->bl[j]) v = 0;
        s->v[j] = v;
        uint e = s->ev[j][v];
        while (e != 0) {
            const uint l = (uint)__builtin_ctz(e);
            e &= e - 1;
            mcq_halton_carry(s, j, l, MCQ_HALTON_BASE(j, ctx));
        }
    }
}

MCQ_INLINE void mcq_halton_stream_point(mcq_halton_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
        mcq_real y;
        if (MCQ_HALTON_PERMUTED && b == 2) {
            y = mcq_u64_to_unit(mcq_reverse_bits64(i) ^ s->flip2);
        } else if (!MCQ_HALTON_PERMUTED && b == 2 && s->exact2) {
            y = mcq_u64_to_unit(mcq_reverse_bits64(i));
        } else if (MCQ_HALTON_MAY_BE_DIRECT(b) && s->L[j] == 0) {
            y = mcq_halton_digits_coord(i, j, ctx);
        } else if (MCQ_HALTON_PERMUTED) {
            y = s->s_hi[j].v;
            const uint *pa = (const uint *)s->pa + s->pc0[j];
            for (uint m = s->L[j]; m-- > 0;) y = s->tab[j][pa[m]] + y;
            y = mcq_clamp_unit(y);
        } else {
            y = s->tab[j][s->v[j]];
            for (uint m = 0; m < s->nhi[j]; ++m) y += s->hi_t[j][m].v;
            y = mcq_clamp_unit(y);
        }
        y = mcq_rand_unit(y, s->shift[j]);
        x[MCQ_HALTON_X0 + j] = y;
    }
}
#else /* MCQ_DIGITS_NESTED */
/* ---- the estimator's stream for owen ---------------------------------------------------
 * mcq_owen_radical_inverse's prefix hash runs from the lowest digit of i up, h_{k+1} =
 * hash(h_k, r_k): the permutation of every digit depends on all the digits below it, so
 * nothing above the lowest digit carries over from one index to the next. What repeats:
 *  - the low L digits (the phase i mod T, T = b^L), with their chain h_L and their partial
 *    sum S_L = ((t_0 + t_1) + ...) + t_{L-1} (the direct formula's x after L digits, the
 *    same operations): a function of the phase only, tabulated once per work-item with
 *    the lanes rotated as in the phase tables above (a step reads one vector);
 *  - digits L .. K_b - 1 and the quotient i / b^K_b of each lane, which change by a carry
 *    when the lane's low part wraps (once in T steps): kept, with r * 0x9e3779b9 +
 *    0x632be5ab and the quotient's half of the tail hash.
 * A point continues the chain from (h_L, S_L) over digits L .. K_b - 1 in the direct
 * formula's order (digits above every index of the work-item are zero, pi(0) = h mod b)
 * and adds the tail: every number is the direct formula's, bit for bit. The dimensions'
 * chains are interleaved, aligned at their last digit, so the hash latencies overlap.
 * Tables: MCQ_OWEN_TAB_BYTES per work-item; each dimension first gets the most digits
 * that fit an equal share, then what is left goes to the smallest bases, a digit at a time
 * (a digit of base b costs b - 1 times the table's size and saves one step per point).
 * Base 2, and a base whose smallest table exceeds the share, take the direct formula. */

#ifndef MCQ_OWEN_TAB_BYTES
#define MCQ_OWEN_TAB_BYTES 524288
#endif
#ifndef MCQ_OWEN_TAB_MAX
#define MCQ_OWEN_TAB_MAX 6561                /* entries of one dimension's table */
#endif
#define MCQ_OWEN_ENTRIES (MCQ_OWEN_TAB_BYTES / (MCQ_W * 12))   /* a double and a uint per lane */
#define MCQ_OWEN_SHARE (MCQ_OWEN_ENTRIES / MCQ_HALTON_D)
#define MCQ_OWEN_DIGITS 21                   /* K_b <= K_3 = 21 */

/* The most low digits with b^L <= t (integer loops, folded for constants). */
inline uint mcq_owen_digits_within(uint b, uint t)
{
    uint L = 0;
    for (ulong p = b; p <= t; p *= b) ++L;
    return L;
}

/* Low digits tabulated at least: the equal share (0: the direct formula). */
inline uint mcq_owen_low_min(uint b)
{
    return b == 2 ? 0 : mcq_owen_digits_within(b, MCQ_OWEN_SHARE < MCQ_OWEN_TAB_MAX ? MCQ_OWEN_SHARE : MCQ_OWEN_TAB_MAX);
}

typedef struct {
    mcq_real_lanes tab_x[MCQ_OWEN_ENTRIES];  /* S_L by phase, lanes rotated; dimension j at off[j] */
    mcq_uint_lanes tab_h[MCQ_OWEN_ENTRIES];  /* h_L */
    ushort ev[MCQ_OWEN_ENTRIES];             /* bit l: lane l's low part wraps at this phase */
    mcq_uint_lanes r[MCQ_HALTON_D][MCQ_OWEN_DIGITS];   /* digit k of each lane, k >= L */
    mcq_uint_lanes rg[MCQ_HALTON_D][MCQ_OWEN_DIGITS];  /* its r * MUL + ADD */
    mcq_uint_lanes tail[MCQ_HALTON_D];       /* the quotient's part of the tail hash */
    ulong high[MCQ_HALTON_D][MCQ_W];         /* i / b^K of each lane */
    double f[MCQ_HALTON_D][MCQ_OWEN_DIGITS]; /* b^-(k+1), by the direct formula's divisions */
    double tscale[MCQ_HALTON_D];             /* b^-(K+1) b: the tail's scale */
    ulong seed[MCQ_HALTON_D];
    uint L[MCQ_HALTON_D];                    /* low digits tabulated */
    uint T[MCQ_HALTON_D];                    /* b^L */
    uint off[MCQ_HALTON_D];                  /* where the table starts */
    uint nd[MCQ_HALTON_D];                   /* digits of the work-item's largest index */
    uint v[MCQ_HALTON_D];                    /* phase k mod T */
} mcq_halton_stream;

/* The quotient's part of the tail hash (mcq_owen_radical_inverse: high_lo, high_hi). */
inline uint mcq_owen_tail_part(ulong high, ulong seed)
{
    return mcq_hash32_scalar((uint)high ^ (uint)(seed >> 32)) ^
           mcq_hash32_scalar((uint)(high >> 32) + 0x85ebca6bu);
}

inline void mcq_owen_set_digit(mcq_halton_stream *s, uint j, uint l, uint k, uint d)
{
    s->r[j][k].s[l] = d;
    s->rg[j][k].s[l] = d * MCQ_OWEN_HASH_MUL + MCQ_OWEN_HASH_ADD;
}

/* Table sizes: the equal share, then the rest to the smallest bases first. */
inline void mcq_owen_layout(mcq_halton_stream *s, const mcq_ctx *ctx)
{
    uint used = 0;
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
        uint t = 1;
        for (uint k = mcq_owen_low_min(b); k > 0; --k) t *= b;
        s->L[j] = mcq_owen_low_min(b);
        s->T[j] = t;
        used += t;
    }
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
        if (s->L[j] == 0) continue;
        while (s->T[j] * b <= MCQ_OWEN_TAB_MAX && s->T[j] * (b - 1) <= MCQ_OWEN_ENTRIES - used) {
            used += s->T[j] * (b - 1);
            s->T[j] *= b;
            ++s->L[j];
        }
    }
    uint off = 0;
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        s->off[j] = off;
        off += s->L[j] == 0 ? 0 : s->T[j];
    }
}

inline void mcq_owen_begin_dim(mcq_halton_stream *s, uint j, const mcq_ulong_lanes *start,
                                   ulong last, const mcq_ctx *ctx)
{
    const uint b = MCQ_HALTON_BASE(j, ctx);
    const ulong seed = mcq_rand_digits_seed(ctx, j);
    s->seed[j] = seed;
    if (mcq_owen_low_min(b) == 0) return;
    const uint K = mcq_owen_digit_count(b), L = s->L[j], T = s->T[j], off = s->off[j];
    double b2r = 1.0 / (double)b;          /* b^-(k+1) as the direct formula's b2r */
    double f[MCQ_OWEN_DIGITS];
    for (uint k = 0; k < K; ++k) { f[k] = b2r; s->f[j][k] = b2r; b2r /= (double)b; }
    s->tscale[j] = b2r * (double)b;
    uint nd = 0;
    for (ulong q = last; q != 0; q /= b) ++nd;
    s->nd[j] = nd;
    s->v[j] = 0;

    uint c[MCQ_W];                         /* lane l's phase at step 0 */
    for (uint u = 0; u < T; ++u) s->ev[off + u] = 0;
    for (uint l = 0; l < MCQ_W; ++l) {
        const ulong i = start->s[l];
        c[l] = (uint)(i % T);
        s->ev[off + (T - c[l]) % T] |= (ushort)(1u << l);
        ulong q = i / T;
        for (uint k = L; k < K; ++k) {
            mcq_owen_set_digit(s, j, l, k, (uint)(q % b));
            q /= b;
        }
        s->high[j][l] = q;
        s->tail[j].s[l] = mcq_owen_tail_part(q, seed);
    }

    /* One period, lane 0's column: row u holds phase (c_0 + u) mod T. An odometer over
     * the low digits with digit 0 slowest extends a prefix's chain rather than recomputing
     * it (level k holds h_k and S_k). */
    mcq_real_lanes *tx = s->tab_x + off;
    mcq_uint_lanes *th = s->tab_h + off;
    uint dg[MCQ_OWEN_DIGITS], hk[MCQ_OWEN_DIGITS + 1];
    double xk[MCQ_OWEN_DIGITS + 1];
    hk[0] = (uint)seed;
    xk[0] = 0.0;
    for (uint k = 0; k < L; ++k) dg[k] = 0;
    uint from = 0;                         /* levels above it are stale */
    for (uint w = 0; w < T; ++w) {
        uint v = 0;
        for (uint k = L; k-- > 0;) v = v * b + dg[k];
        for (uint k = from; k < L; ++k) {
            const uint r = dg[k];
            const double t = (double)mcq_owen_digit_scalar(r, hk[k], b) * f[k];
            xk[k + 1] = xk[k] + t;
            hk[k + 1] = mcq_hash32_scalar(hk[k] ^ (r * MCQ_OWEN_HASH_MUL + MCQ_OWEN_HASH_ADD));
        }
        const uint u = v >= c[0] ? v - c[0] : v + T - c[0];
        tx[u].s[0] = xk[L];
        th[u].s[0] = hk[L];
        uint k = L;                        /* the next: digit L - 1 fastest */
        while (k-- > 0) {
            if (++dg[k] < b) break;
            dg[k] = 0;
        }
        from = k < L ? k : 0;
    }
    /* The other lanes: phase (c_l + u) mod T is lane 0's row (c_l - c_0 + u) mod T. */
    for (uint u = 0; u < T; ++u) {
        for (uint l = 1; l < MCQ_W; ++l) {
            const uint d = (c[l] >= c[0] ? c[l] - c[0] : c[l] + T - c[0]) + u;
            const uint p = d < T ? d : d - T;
            tx[u].s[l] = tx[p].s[0];
            th[u].s[l] = th[p].s[0];
        }
    }
}

MCQ_INLINE void mcq_halton_stream_begin(mcq_halton_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    mcq_ulong_lanes start;
    start.v = i0;
    ulong last = 0;                        /* the largest index any lane reaches */
    for (uint l = 0; l < MCQ_W; ++l) {
        const ulong e = start.s[l] + (MCQ_BLOCK - 1);
        last = e > last ? e : last;
    }
    mcq_owen_layout(s, ctx);
    for (uint j = 0; j < MCQ_HALTON_D; ++j) mcq_owen_begin_dim(s, j, &start, last, ctx);
}

/* Lane l of dimension j: its low part wrapped, carry into digits L .. and the quotient. */
inline void mcq_owen_carry(mcq_halton_stream *s, uint j, uint l, uint b)
{
    const uint K = mcq_owen_digit_count(b);
    for (uint k = s->L[j]; k < K; ++k) {
        uint d = s->r[j][k].s[l] + 1u;
        const bool wrap = (d == b);
        if (wrap) d = 0;
        mcq_owen_set_digit(s, j, l, k, d);
        if (!wrap) return;
    }
    const ulong q = ++s->high[j][l];
    s->tail[j].s[l] = mcq_owen_tail_part(q, s->seed[j]);
}

/* Move from local offset k_next - 1 to k_next. */
MCQ_INLINE void mcq_halton_stream_next(mcq_halton_stream *s, uint k_next, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
        if (mcq_owen_low_min(b) == 0) continue;
        uint v = s->v[j] + 1;
        if (v == s->T[j]) v = 0;
        s->v[j] = v;
        uint e = s->ev[s->off[j] + v];
        while (e != 0) {
            const uint l = (uint)__builtin_ctz(e);
            e &= e - 1;
            mcq_owen_carry(s, j, l, b);
        }
    }
}

/* Step n of MCQ_OWEN_DIGITS takes digit K_b - MCQ_OWEN_DIGITS + n of every dimension (the
 * chains end together), from the table's digits L on; each dimension's terms are added in
 * the direct formula's order. */
MCQ_INLINE void mcq_halton_stream_point(mcq_halton_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    mcq_real xs[MCQ_HALTON_D];
    mcq_uint hs[MCQ_HALTON_D];
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
        if (mcq_owen_low_min(b) == 0) continue;
        const uint u = s->off[j] + s->v[j];
        xs[j] = s->tab_x[u].v;
        hs[j] = s->tab_h[u].v;
    }
#pragma nounroll
    for (uint n = 0; n < MCQ_OWEN_DIGITS; ++n) {
        MCQ_UNROLL_D
        for (uint j = 0; j < MCQ_HALTON_D; ++j) {
            const uint b = MCQ_HALTON_BASE(j, ctx);
            const uint K = mcq_owen_digit_count(b);
            if (mcq_owen_low_min(b) == 0 || n + K < MCQ_OWEN_DIGITS) continue;
            const uint k = n + K - MCQ_OWEN_DIGITS;
            if (k < s->L[j]) continue;
            const mcq_uint h = hs[j];
            if (k < s->nd[j]) {
                xs[j] += mcq_convert_real_uint(mcq_owen_digit(s->r[j][k].v, h, b)) * s->f[j][k];
                hs[j] = mcq_hash32(h ^ s->rg[j][k].v);
            } else {
                xs[j] += mcq_convert_real_uint(h % b) * s->f[j][k];
                hs[j] = mcq_hash32(h ^ (mcq_uint)MCQ_OWEN_HASH_ADD);
            }
        }
    }
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_HALTON_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
        mcq_real y;
        if (mcq_owen_low_min(b) == 0) {
            y = mcq_owen_radical_inverse(i, b, s->seed[j]);
        } else {
            const mcq_uint t_hi = mcq_hash32(hs[j] ^ s->tail[j].v);
            const mcq_uint t_lo = mcq_hash32(t_hi ^ (mcq_uint)0x27d4eb2fu);
            y = mcq_clamp_unit(xs[j] + mcq_u32x2_to_unit(t_hi, t_lo) * s->tscale[j]);
        }
        x[MCQ_HALTON_X0 + j] = y;
    }
}
#endif /* MCQ_RAND_DIGITS */
#endif /* the streams */

#pragma OPENCL FP_CONTRACT ON
#endif
