/* sampler_halton.h: the Halton sequence, radical inverses of i in the first d primes.
 *
 * randomize (one -D): MCQ_RANDOMIZE_NONE, or MCQ_RANDOMIZE_PERMUTE_DIGITS (an independent
 * random permutation of the digits 0..b-1 for every dimension and digit position, Owen
 * 2017 "A randomized Halton algorithm in R"; hash based, so no host tables).
 * The unrandomized arithmetic is scipy.stats.qmc.Halton's, operation for operation
 * (digit times b^-k with b^-k built by repeated division), so points equal it bit for bit.
 * Bases: ctx->table holds the primes; a build for fixed MCQ_D may define
 * MCQ_HALTON_BASES so the divisions are by constants (the estimator's stream needs it).
 *
 * The estimator's stream (below) gives the same numbers as the direct formulas without
 * dividing per point: see its comment.
 */
#ifndef MCQ_SAMPLER_HALTON_H
#define MCQ_SAMPLER_HALTON_H
#include "mcq_common.h"
#include "scramble.h"

/* Products and sums round separately, as in scipy (and a stream must match the direct
 * formula bit for bit). */
#pragma OPENCL FP_CONTRACT OFF

#ifdef MCQ_HALTON_BASES
__constant uint mcq_halton_bases[] = { MCQ_HALTON_BASES };
#define MCQ_HALTON_BASE(j, ctx) mcq_halton_bases[(j)]
#else
#define MCQ_HALTON_BASE(j, ctx) ((uint)(ctx)->table[(j)])
#endif

/* Digits of a 64-bit index in base 2 (the most of any base). */
#define MCQ_HALTON_MAX_DIGITS 64

/* ---- direct formulas: a coordinate from the digits of i ------------------------------- */
/* scipy's loop: x += r * b2r; b2r /= base, least significant digit of i first; once every
 * lane's quotient is zero the remaining digits would add exact zeros. While every lane's
 * index is below 2^32 the same loop runs in 32-bit arithmetic, whose division by a
 * constant base vectorizes (64-bit division does not). */
MCQ_INLINE mcq_real mcq_radical_inverse(mcq_ulong i, uint base)
{
    mcq_real x = (mcq_real)0.0;
    double b2r = 1.0 / (double)base;
    if (!MCQ_ANY((i >> 32) != (mcq_ulong)0)) {
        mcq_uint q = mcq_convert_uint(i);
        while (MCQ_ANY(q != (mcq_uint)0)) {
            const mcq_real t = mcq_convert_real_uint(q % base) * b2r;
            x += t;
            b2r /= (double)base;
            q /= base;
        }
    } else {
        mcq_ulong q = i;
        while (MCQ_ANY(q != (mcq_ulong)0)) {
            const mcq_real t = mcq_convert_real_ulong(q % (ulong)base) * b2r;
            x += t;
            b2r /= (double)base;
            q /= (ulong)base;
        }
    }
    return mcq_clamp_unit(x);
}

/* Digits that still change a double: base^-k > 2^-54 (scipy's count). */
inline uint mcq_halton_digit_count(uint base)
{
    uint count = 0;
    double b2r = 1.0;
    while (b2r > 0x1p-54) { b2r /= (double)base; ++count; }
    return count - 1;
}

inline ulong mcq_halton_perm_seed(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 3u); }

/* The permutation of digit position k. */
inline uint mcq_halton_digit_perm(ulong perm_seed, uint k) { return (uint)mcq_mix64(perm_seed + k); }

/* permute_digits: t_k = perm_k(d_k) b^-(k+1) over all mcq_halton_digit_count(b) digits
 * (zero digits of i too: they permute to nonzero digits), summed from the smallest term
 * up, x = t_0 + (t_1 + (... + t_{c-1})): then the digits above an index's own are a
 * constant inner sum, which the stream computes once. */
MCQ_INLINE mcq_real mcq_scrambled_radical_inverse(mcq_ulong i, uint base, ulong perm_seed)
{
    const uint count = mcq_halton_digit_count(base);
    mcq_real t[MCQ_HALTON_MAX_DIGITS];
    double b2r = 1.0 / (double)base;
    mcq_ulong q = i;
    for (uint k = 0; k < count; ++k) {
        const mcq_uint r = mcq_convert_uint(q % (ulong)base);
        t[k] = mcq_convert_real_uint(mcq_permute(r, base, mcq_halton_digit_perm(perm_seed, k))) * b2r;
        b2r /= (double)base;
        q /= (ulong)base;
    }
    mcq_real x = (mcq_real)0.0;
    for (uint k = count; k-- > 0;) x = t[k] + x;
    return mcq_clamp_unit(x);
}

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    const uint base = MCQ_HALTON_BASE(j, ctx);
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    return mcq_scrambled_radical_inverse(i, base, mcq_halton_perm_seed(ctx, j));
#else
    return mcq_radical_inverse(i, base);
#endif
}

#if defined(MCQ_D) && defined(MCQ_HALTON_BASES) && MCQ_D <= 64
/* ---- the estimator's stream ---------------------------------------------------------
 * Lane l walks i = i0_l + k. Split i's base-b digits into the low L (i mod b^L) and the
 * high ones. The low part of lane l at step k is (c_l + k) mod b^L with c_l = i0_l mod
 * b^L, so anything that depends on the low digits only has period b^L in k and can be
 * tabulated once per work-item by phase v = k mod b^L, every lane in one vector: a step
 * reads one vector, the same address for every lane. The high digits change when a lane's
 * low part wraps, once in b^L steps per lane; those carries are scalar updates.
 *  - none: x = (...((P(low) + t_L) + t_{L+1}) + ...) in scipy's order, P the sum of the
 *    low terms, tabulated; the high terms t_m (m >= L) are kept per lane.
 *  - permute_digits: x = T_0 + (T_1 + (... + (T_{L-1} + S))), T_m tabulated by the
 *    phase mod b^(m+1), S the inner sum of the high and the constant digits, per lane.
 * Base 2 needs no tables: its terms are exact binary digits, so x is the bit-reversed
 * index (unscrambled: exactly scipy's value while i < 2^53; beyond, the direct formula)
 * or that with digits flipped.
 * A base whose smallest table does not fit (b > MCQ_HALTON_TAB) uses the direct formula.
 * Every number is the direct formula's: the same products, added in the same order. */
#define MCQ_HALTON_STREAM 1

/* Table entries per dimension: at most 512 vectors, MCQ_HALTON_TAB_BYTES per work-item
 * in all. */
#ifndef MCQ_HALTON_TAB_BYTES
#define MCQ_HALTON_TAB_BYTES 131072
#endif
#define MCQ_HALTON_TAB_FIT (MCQ_HALTON_TAB_BYTES / (MCQ_D * MCQ_W * 8))
#define MCQ_HALTON_TAB (MCQ_HALTON_TAB_FIT < 512 ? MCQ_HALTON_TAB_FIT : 512)
#define MCQ_HALTON_LOW_MAX 9   /* b^L <= 512 */
#define MCQ_HALTON_HI 40       /* high digits: base 3 has 41 digits below 2^64, L >= 1 */

/* Whether base b may get no table (L = 0, see mcq_halton_begin_dim): a compile-time
 * bound, so that the direct formula is compiled only into the dimensions that may need it
 * (base 2 unscrambled beyond 2^53; a permuted base whose high terms may not fit, with at
 * most 53 digits). */
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
#define MCQ_HALTON_MAY_BE_DIRECT(b) \
    ((b) > MCQ_HALTON_TAB || 53u * (b) > (MCQ_HALTON_TAB - (b)) * MCQ_W)
#else
#define MCQ_HALTON_MAY_BE_DIRECT(b) ((b) == 2 || (b) > MCQ_HALTON_TAB)
#endif

typedef union { mcq_real v; double s[MCQ_W]; } mcq_real_lanes;
typedef union { mcq_ulong v; ulong s[MCQ_W]; } mcq_ulong_lanes;

typedef struct {
    uint L[MCQ_D];          /* low digits tabulated; 0: base 2's or the direct formula */
    uint nhi[MCQ_D];        /* high digits kept per lane */
    uint bl[MCQ_D];         /* b^L */
    uint v[MCQ_D];          /* phase k mod b^L */
    ushort ev[MCQ_D][MCQ_HALTON_TAB];      /* bit l: lane l's low part wraps at this phase */
    mcq_real tab[MCQ_D][MCQ_HALTON_TAB];
    mcq_real_lanes hi_t[MCQ_D][MCQ_HALTON_HI];  /* term of high digit L + m */
    ushort hd[MCQ_D][MCQ_W][MCQ_HALTON_HI];     /* high digit L + m of each lane */
    double f[MCQ_D][MCQ_HALTON_HI];             /* b^-(L + m + 1) */
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    uint pv[MCQ_D][MCQ_HALTON_LOW_MAX];    /* phase k mod b^(m+1) of low digit m's table */
    uint pn[MCQ_D][MCQ_HALTON_LOW_MAX];    /* b^(m+1) */
    uint po[MCQ_D][MCQ_HALTON_LOW_MAX];    /* where that table starts in tab */
    uint hoff[MCQ_D];                      /* tab[j] as doubles: permuted high terms */
    mcq_real_lanes s_hi[MCQ_D];            /* the inner sum S */
    double tail[MCQ_D];                    /* its digits above every index: zeros, permuted */
    ulong perm_seed[MCQ_D];
    mcq_ulong flip2;                       /* base 2: the permuted zero digits, as bits */
#endif
    bool exact2;            /* unscrambled base 2 by bit reversal: every index < 2^53 */
} mcq_stream;

/* The term of high digit L + m of dimension j with value d. */
inline double mcq_halton_hi_term(const mcq_stream *s, uint j, uint m, uint d, uint b)
{
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    /* Tabulated behind the phase tables: a carry must not hash. */
    return ((const double *)s->tab[j])[s->hoff[j] + m * b + d];
#else
    const double t = (double)d * s->f[j][m];
    return t;
#endif
}

#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
inline void mcq_halton_inner_sum(mcq_stream *s, uint j, uint l)
{
    double x = s->tail[j];
    for (uint m = s->nhi[j]; m-- > 0;) x = s->hi_t[j][m].s[l] + x;
    s->s_hi[j].s[l] = x;
}
#endif

/* Table of n vectors from a table q of one period: lane l reads q from offset c[l] on. */
inline void mcq_halton_rotate(mcq_real_lanes *tab, const double *q, uint n, const uint *c)
{
    for (uint l = 0; l < MCQ_W; ++l) {
        const uint c0 = c[l] % n;
        for (uint u = 0; u < n - c0; ++u) tab[u].s[l] = q[c0 + u];
        for (uint u = n - c0; u < n; ++u) tab[u].s[l] = q[u - (n - c0)];
    }
}

inline void mcq_halton_begin_dim(mcq_stream *s, uint j, const mcq_ulong_lanes *start,
                                 ulong last, const mcq_ctx *ctx)
{
    const uint b = MCQ_HALTON_BASE(j, ctx);
    s->L[j] = 0;
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    const ulong perm_seed = mcq_halton_perm_seed(ctx, j);
    s->perm_seed[j] = perm_seed;
    if (b == 2) {
        /* A permutation of {0, 1} flips or keeps a digit: perm_k(d) = d ^ perm_k(0). */
        ulong flip = 0;
        for (uint k = 0; k < mcq_halton_digit_count(2); ++k)
            flip |= (ulong)mcq_permute_scalar(0, 2, mcq_halton_digit_perm(perm_seed, k)) << (63 - k);
        s->flip2 = (mcq_ulong)flip;
        return;
    }
#else
    if (b == 2) return;   /* bit reversal, or the direct formula beyond 2^53 */
#endif
    /* The low digits: the largest table that fits. */
    uint L = 0, bl = 1, used = 0;
    while (L < MCQ_HALTON_LOW_MAX) {
        const uint next = bl * b;
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
        if (used + next > MCQ_HALTON_TAB) break;
        s->po[j][L] = used;
        s->pn[j][L] = next;
        s->pv[j][L] = 0;
        used += next;
#else
        if (next > MCQ_HALTON_TAB) break;
#endif
        bl = next;
        ++L;
    }
    uint digits = 0;                       /* of the largest index of the work-item */
    for (ulong q = last; q != 0; q /= b) ++digits;
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    /* The permuted terms of the high digits, b per digit, go behind the phase tables:
     * drop low digits until they fit. */
    const uint count = mcq_halton_digit_count(b);
    uint top;
    for (;; --L) {
        top = digits > L ? digits : L;
        if (top > count) top = count;
        if (L == 0 || (top - L) * b <= (MCQ_HALTON_TAB - s->po[j][L - 1] - s->pn[j][L - 1]) * MCQ_W)
            break;
        bl /= b;
    }
    if (L == 0) return;
    s->hoff[j] = (s->po[j][L - 1] + s->pn[j][L - 1]) * MCQ_W;
    const uint nf = count;
#else
    if (L == 0) return;
    const uint top = digits > L ? digits : L;  /* digits summed: those of any index here */
    const uint nf = top;
#endif
    s->L[j] = L;
    s->bl[j] = bl;
    s->v[j] = 0;
    s->nhi[j] = top - L;
    double f[MCQ_HALTON_MAX_DIGITS];       /* b^-(k+1), by scipy's repeated division */
    double b2r = 1.0 / (double)b;
    for (uint k = 0; k < nf; ++k) { f[k] = b2r; b2r /= (double)b; }
    for (uint m = 0; m < top - L; ++m) s->f[j][m] = f[L + m];
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    double tail = 0.0;
    for (uint k = count; k-- > top;) {
        const double t = (double)mcq_permute_scalar(0, b, mcq_halton_digit_perm(perm_seed, k)) * f[k];
        tail = t + tail;
    }
    s->tail[j] = tail;
#endif
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    for (uint m = 0; m < top - L; ++m) {
        const uint perm = mcq_halton_digit_perm(perm_seed, L + m);
        for (uint d = 0; d < b; ++d) {
            const double t = (double)mcq_permute_scalar(d, b, perm) * f[L + m];
            ((double *)s->tab[j])[s->hoff[j] + m * b + d] = t;
        }
    }
#endif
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
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
        mcq_halton_inner_sum(s, j, l);
#endif
    }
    /* One period of the tabulated terms, by an odometer over the low digits. */
    double q[MCQ_HALTON_TAB];
    uint dg[MCQ_HALTON_LOW_MAX];
    mcq_real_lanes *tab = (mcq_real_lanes *)s->tab[j];
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    for (uint m = 0; m < L; ++m) {
        /* T_m over its period b^(m+1): digit m of the phase, permuted. */
        const uint pn = s->pn[j][m], run = pn / b;
        const uint perm = mcq_halton_digit_perm(perm_seed, m);
        for (uint d = 0; d < b; ++d) {
            const double t = (double)mcq_permute_scalar(d, b, perm) * f[m];
            for (uint r = 0; r < run; ++r) q[d * run + r] = t;
        }
        mcq_halton_rotate(tab + s->po[j][m], q, pn, c);
    }
#else
    for (uint m = 0; m < L; ++m) dg[m] = 0;
    for (uint r = 0; r < bl; ++r) {
        double x = 0.0;
        for (uint m = 0; m < L; ++m) {
            const double t = (double)dg[m] * f[m];
            x += t;
        }
        q[r] = x;
        for (uint m = 0; m < L && ++dg[m] == b; ++m) dg[m] = 0;
    }
    mcq_halton_rotate(tab, q, bl, c);
#endif
}

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    mcq_ulong_lanes start;
    start.v = i0;
    /* The largest index any lane reaches (the lanes walk consecutive blocks). */
    const ulong last = start.s[MCQ_W - 1] + (MCQ_BLOCK - 1);
    s->exact2 = last < (1UL << 53);
    for (uint j = 0; j < MCQ_D; ++j) mcq_halton_begin_dim(s, j, &start, last, ctx);
}

/* Lane l of dimension j: its low part wrapped, carry into the high digits. */
inline void mcq_halton_carry(mcq_stream *s, uint j, uint l, uint b)
{
    for (uint m = 0; m < s->nhi[j]; ++m) {
        uint d = s->hd[j][l][m] + 1u;
        const bool wrap = (d == b);
        if (wrap) d = 0;
        s->hd[j][l][m] = (ushort)d;
        s->hi_t[j][m].s[l] = mcq_halton_hi_term(s, j, m, d, b);
        if (!wrap) break;
    }
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    mcq_halton_inner_sum(s, j, l);
#endif
}

/* Move from local offset k_next - 1 to k_next. */
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j) {
        if (s->L[j] == 0) continue;
        uint v = s->v[j] + 1;
        if (v == s->bl[j]) v = 0;
        s->v[j] = v;
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
        for (uint m = 0; m < s->L[j]; ++m) {
            uint p = s->pv[j][m] + 1;
            if (p == s->pn[j][m]) p = 0;
            s->pv[j][m] = p;
        }
#endif
        uint e = s->ev[j][v];
        while (e != 0) {
            const uint l = (uint)__builtin_ctz(e);
            e &= e - 1;
            mcq_halton_carry(s, j, l, MCQ_HALTON_BASE(j, ctx));
        }
    }
}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j) {
        const uint b = MCQ_HALTON_BASE(j, ctx);
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
        if (b == 2) {
            x[j] = mcq_u64_to_unit(mcq_reverse_bits64(i) ^ s->flip2);
            continue;
        }
#else
        if (b == 2 && s->exact2) {
            x[j] = mcq_u64_to_unit(mcq_reverse_bits64(i));
            continue;
        }
#endif
        if (MCQ_HALTON_MAY_BE_DIRECT(b) && s->L[j] == 0) {
            x[j] = mcq_sampler_coord(i, j, ctx);
            continue;
        }
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
        mcq_real y = s->s_hi[j].v;
        for (uint m = s->L[j]; m-- > 0;) y = s->tab[j][s->po[j][m] + s->pv[j][m]] + y;
#else
        mcq_real y = s->tab[j][s->v[j]];
        for (uint m = 0; m < s->nhi[j]; ++m) y += s->hi_t[j][m].v;
#endif
        x[j] = mcq_clamp_unit(y);
    }
}
#endif /* the stream */

#pragma OPENCL FP_CONTRACT ON
#ifndef MCQ_HALTON_STREAM
#include "stream_direct.h"
#endif
#endif
