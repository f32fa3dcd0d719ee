/* Native CPU kernel of the afc-graph D2Q9 step (native.py beside it builds and loads it).
 *
 * It performs exactly the step of step_rebuilt (afc_graph/solver/step.py) with the same tables:
 * links (interpolated bounce-back with the moving-wall and jet terms and the per-jet mass
 * correction), momentum-exchange force, outlet anti-bounce-back, a fused pull-stream and
 * collision (TRT with its own bulk relaxation) over every node, the boundary nodes rebuilt and collided again, solid
 * nodes reset. Why native: torch.compile's CPU code for the fused pull + collide keeps
 * three passes with masked loads and intermediates (measured 14 ns per node at 40 cells/D,
 * against 4-5 ns for the single pass below).
 *
 * Compiled twice, with REAL = float and REAL = double (SUFFIX _f32 / _f64). Populations
 * of one flow are one (9, X, Y) block; every index in the tables is flat in that block.
 */
#include <stdint.h>

#ifndef REAL
#define REAL float
#endif
#ifndef SUFFIX
#define SUFFIX _f32
#endif
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)

/* The arrays of the step tables, in the order of the native fields of StepTables (tables.py).
 * native.py builds the ctypes mirror of this struct from StepTables and compares its layout with
 * lbm_layout() at load: a field added on one side only stops the kernel from loading. */
#define TABLE_ARRAYS(X)                                                                              \
    X(REAL, omega_plus) X(REAL, omega_minus) X(REAL, omega_bulk)   /* (nx) per column */            \
    X(int64_t, idle_lo) X(int64_t, idle_hi) /* (nx) per column: rows [lo, hi) idle under a box, not computed */ \
    X(int64_t, source1) X(int64_t, source2) X(int64_t, source3)    /* (L) interpolation sources */  \
    X(REAL, weight1) X(REAL, weight2) X(REAL, weight3)                                              \
    X(REAL, wall_term) X(REAL, jet_term)                                                            \
    X(int64_t, jet_id)                  /* (L) 0: no jet, 1: upper, 2: lower */                     \
    X(REAL, jet_shape)                  /* (L) share of its jet's residual */                       \
    X(int64_t, link_slot)               /* (L) slot in the (9, Nb) boundary block */                \
    X(int64_t, cylinder)                /* (Lc) link index */                                       \
    X(REAL, cylinder_c) X(REAL, cylinder_uj)                       /* (Lc, 2) */                    \
    X(int64_t, bsrc) X(int64_t, bdest)  /* (9 Nb) pull sources and destinations */                  \
    X(REAL, b_omega_plus) X(REAL, b_omega_minus) X(REAL, b_omega_bulk)             /* (Nb) */       \
    X(int64_t, outlet_node)             /* (No) */                                                  \
    X(int64_t, outlet_slot)             /* (3, No) slots of directions 3, 6, 7 */                   \
    X(int64_t, solid_node)              /* (Ns) */

#define AS_LENGTH(type, name) int64_t len_##name;
#define AS_POINTER(type, name) const type *name;
#define AS_NAME(type, name) "," #type " " #name

typedef struct {
    int64_t nx, ny, jet_correct, incompressible;
    TABLE_ARRAYS(AS_LENGTH)
    TABLE_ARRAYS(AS_POINTER)
    REAL *scratch; /* (L + 9 Nb) */
} Tables;

const char *CAT(lbm_layout, SUFFIX)(void) { return "nx,ny,jet_correct,incompressible" TABLE_ARRAYS(AS_NAME); }

/* The nine source and nine destination streams never overlap (f and o are different buffers). */
#if defined(__clang__)
#define VECTORIZE_SAFELY _Pragma("clang loop vectorize(assume_safety)")
#elif defined(__GNUC__)
#define VECTORIZE_SAFELY _Pragma("GCC ivdep")
#else
#define VECTORIZE_SAFELY
#endif

static const REAL W0 = (REAL)(4.0 / 9.0), W1 = (REAL)(1.0 / 9.0), W5 = (REAL)(1.0 / 36.0);

/* Collision of the nine pulled populations p0..p8 (direction order of lattice.py): TRT with rates
 * wp (even) and wm (odd), the energy moment e and the energy-square moment eps relaxed at wb
 * instead of wp (step.py: collide). Moment weights: e -4 (rest), -1 (axes), 2 (diagonals);
 * eps 4, -2, 1. INC: 1 for the incompressible equilibrium (u = j, only the mass term times rho),
 * 0 for the compressible one (a constant in the loops, so each form compiles to its own code). */
#define COLLIDE(INC, p0, p1, p2, p3, p4, p5, p6, p7, p8, wp, wm, wb, o0, o1, o2, o3, o4, o5, o6, o7, o8) do { \
    const REAL rho_ = p0 + p1 + p2 + p3 + p4 + p5 + p6 + p7 + p8;                               \
    const REAL inv_ = (INC) ? (REAL)1 : (REAL)1 / rho_; /* the compressible loop's slowest instruction */ \
    const REAL ux_ = ((p1 + p5 + p8) - (p3 + p6 + p7)) * inv_;                                    \
    const REAL uy_ = ((p2 + p5 + p6) - (p4 + p7 + p8)) * inv_;                                    \
    const REAL usq_ = (REAL)1.5 * (ux_ * ux_ + uy_ * uy_);                                        \
    const REAL hp_ = (REAL)0.5 * (wp), hm_ = (REAL)0.5 * (wm);                                    \
    const REAL r1_ = W1 * rho_, r5_ = W5 * rho_;                                                  \
    const REAL n0_ = (INC) ? p0 - W0 * (rho_ - usq_) : p0 - W0 * rho_ * ((REAL)1 - usq_);         \
    REAL axes_ = 0, diagonals_ = 0; /* sums of the non-equilibrium over the axis and diagonal directions */ \
    o0 = p0 - (wp) * n0_;                                                                         \
    PAIR(INC, p1, p3, ux_, W1, r1_, o1, o3, axes_);                                               \
    PAIR(INC, p2, p4, uy_, W1, r1_, o2, o4, axes_);                                               \
    PAIR(INC, p5, p7, ux_ + uy_, W5, r5_, o5, o7, diagonals_);                                    \
    PAIR(INC, p6, p8, uy_ - ux_, W5, r5_, o6, o8, diagonals_);                                    \
    const REAL rate_ = ((wb) - (wp)) / (REAL)36;                                                  \
    const REAL de_ = rate_ * ((REAL)-4 * n0_ - axes_ + (REAL)2 * diagonals_);                     \
    const REAL dq_ = rate_ * ((REAL)4 * n0_ - (REAL)2 * axes_ + diagonals_);                      \
    const REAL da_ = -de_ - (REAL)2 * dq_, dd_ = (REAL)2 * de_ + dq_;                             \
    o0 -= (REAL)-4 * de_ + (REAL)4 * dq_;                                                         \
    o1 -= da_; o2 -= da_; o3 -= da_; o4 -= da_;                                                   \
    o5 -= dd_; o6 -= dd_; o7 -= dd_; o8 -= dd_;                                                   \
} while (0)

/* Directions i and opp(i) with c_i . u = cu, weight w and weight * rho = wr; adds their
 * non-equilibrium to sum. */
#define PAIR(INC, pi, pj, cu, w, wr, oi, oj, sum) do {                                            \
    const REAL even_ = (INC) ? (wr) + (w) * ((REAL)4.5 * (cu) * (cu) - usq_)                      \
                             : (wr) * ((REAL)1 + (REAL)4.5 * (cu) * (cu) - usq_);                 \
    const REAL odd_ = (INC) ? (w) * (REAL)3 * (cu) : (wr) * (REAL)3 * (cu);                       \
    const REAL ni_ = pi - (even_ + odd_), nj_ = pj - (even_ - odd_);                              \
    const REAL sym_ = hp_ * (ni_ + nj_), anti_ = hm_ * (ni_ - nj_);                               \
    sum += ni_ + nj_;                                                                             \
    oi = pi - sym_ - anti_;                                                                       \
    oj = pj - sym_ + anti_;                                                                       \
} while (0)

/* Upstream offset of direction d in the flat (X, Y) layout: c_x * ny + c_y. */
static inline int64_t shift(int d, int64_t ny) {
    static const int cx[9] = {0, 1, 0, -1, 0, 1, -1, -1, 1};
    static const int cy[9] = {0, 0, 1, 0, -1, 1, 1, -1, -1};
    return cx[d] * ny + cy[d];
}

/* Pull + collide of every node of column x. Every pull is a fixed offset in the flow's (9, X, Y)
 * block, so one vectorised loop serves every column: a pull from beyond the plane's edge (the first
 * and last columns, the first and last rows) reads a population of the neighbouring plane, which is
 * still inside the block. Those pulls feed only boundary nodes, which are rebuilt afterwards, and
 * ghost-column populations, which the interfaces overwrite before they are read. */
static void bulk_column(const Tables *t, const REAL *restrict f, REAL *restrict o, int64_t x) {
    const int64_t ny = t->ny, xy = t->nx * ny, base = x * ny;
    const REAL wp = t->omega_plus[x], wm = t->omega_minus[x], wb = t->omega_bulk[x];
    const REAL *restrict s0 = f + base, *restrict s1 = f + xy + base - shift(1, ny),
               *restrict s2 = f + 2 * xy + base - shift(2, ny), *restrict s3 = f + 3 * xy + base - shift(3, ny),
               *restrict s4 = f + 4 * xy + base - shift(4, ny), *restrict s5 = f + 5 * xy + base - shift(5, ny),
               *restrict s6 = f + 6 * xy + base - shift(6, ny), *restrict s7 = f + 7 * xy + base - shift(7, ny),
               *restrict s8 = f + 8 * xy + base - shift(8, ny);
    REAL *restrict d0 = o + base, *restrict d1 = o + xy + base, *restrict d2 = o + 2 * xy + base,
         *restrict d3 = o + 3 * xy + base, *restrict d4 = o + 4 * xy + base, *restrict d5 = o + 5 * xy + base,
         *restrict d6 = o + 6 * xy + base, *restrict d7 = o + 7 * xy + base, *restrict d8 = o + 8 * xy + base;
#define COLUMN_LOOP(INC, Y0, Y1)                                                                  \
    VECTORIZE_SAFELY                                                                              \
    for (int64_t y = (Y0); y < (Y1); ++y) {                                                       \
        const REAL p0 = s0[y], p1 = s1[y], p2 = s2[y], p3 = s3[y], p4 = s4[y], p5 = s5[y],       \
                   p6 = s6[y], p7 = s7[y], p8 = s8[y];                                            \
        COLLIDE(INC, p0, p1, p2, p3, p4, p5, p6, p7, p8, wp, wm, wb,                              \
                d0[y], d1[y], d2[y], d3[y], d4[y], d5[y], d6[y], d7[y], d8[y]);                   \
    }
    /* rows [lo, hi) are idle (under a finer box: reset to rest after the step, never read) */
    const int64_t lo = t->idle_lo[x], hi = t->idle_hi[x];
    if (t->incompressible) {
        COLUMN_LOOP(1, 0, lo)
        COLUMN_LOOP(1, hi, ny)
    } else {
        COLUMN_LOOP(0, 0, lo)
        COLUMN_LOOP(0, hi, ny)
    }
#undef COLUMN_LOOP
}

/* One step of one flow: post-collision f -> post-collision o; force (2) in lattice units. */
static void step_flow(const Tables *t, const REAL *restrict f, REAL *restrict o, REAL q, REAL *force) {
    const int64_t xy = t->nx * t->ny, nl = t->len_source1, nb = t->len_b_omega_plus, no = t->len_outlet_node;
    REAL *value = t->scratch, *local = t->scratch + nl;
    REAL leak[3] = {0, 0, 0};
    for (int64_t l = 0; l < nl; ++l) {
        const REAL g1 = f[t->source1[l]], jet = t->jet_term[l] * q;
        const REAL v = t->weight1[l] * g1 + t->weight2[l] * f[t->source2[l]] + t->weight3[l] * f[t->source3[l]]
                       + t->wall_term[l] + jet;
        value[l] = v;
        leak[t->jet_id[l]] += v - g1 - jet;
    }
    if (t->jet_correct)
        for (int64_t l = 0; l < nl; ++l)
            if (t->jet_id[l]) value[l] -= leak[t->jet_id[l]] * t->jet_shape[l];
    REAL fx = 0, fy = 0;
    for (int64_t k = 0; k < t->len_cylinder; ++k) {
        const int64_t l = t->cylinder[k];
        const REAL g = f[t->source1[l]], v = value[l];
        fx -= (g + v) * t->cylinder_c[2 * k] + q * (g - v) * t->cylinder_uj[2 * k];
        fy -= (g + v) * t->cylinder_c[2 * k + 1] + q * (g - v) * t->cylinder_uj[2 * k + 1];
    }
    force[0] = fx;
    force[1] = fy;
    for (int64_t m = 0; m < 9 * nb; ++m) local[m] = f[t->bsrc[m]];
    for (int64_t k = 0; k < no; ++k) {  /* anti-bounce-back at rho = 1 for directions 3, 6, 7 */
        const int64_t n = t->outlet_node[k];
        REAL p[9];
        for (int d = 0; d < 9; ++d) p[d] = f[d * xy + n];
        /* the velocity is the momentum over the density, or over 1 with the incompressible equilibrium */
        const REAL den = t->incompressible ? (REAL)1 : p[0] + p[1] + p[2] + p[3] + p[4] + p[5] + p[6] + p[7] + p[8];
        const REAL ux = ((p[1] + p[5] + p[8]) - (p[3] + p[6] + p[7])) / den;
        const REAL uy = ((p[2] + p[5] + p[6]) - (p[4] + p[7] + p[8])) / den;
        const REAL usq = (REAL)1.5 * (ux * ux + uy * uy);
        const REAL cu3 = -ux, cu6 = uy - ux, cu7 = -ux - uy;
        local[t->outlet_slot[k]] = -p[1] + 2 * W1 * ((REAL)1 + (REAL)4.5 * cu3 * cu3 - usq);
        local[t->outlet_slot[no + k]] = -p[8] + 2 * W5 * ((REAL)1 + (REAL)4.5 * cu6 * cu6 - usq);
        local[t->outlet_slot[2 * no + k]] = -p[5] + 2 * W5 * ((REAL)1 + (REAL)4.5 * cu7 * cu7 - usq);
    }
    for (int64_t l = 0; l < nl; ++l) local[t->link_slot[l]] = value[l];  /* links win at the outlet corners */
    for (int64_t x = 0; x < t->nx; ++x) bulk_column(t, f, o, x);
    for (int64_t k = 0; k < nb; ++k) {
        REAL *b = local + k;
        REAL r[9];
        COLLIDE(t->incompressible, b[0], b[nb], b[2 * nb], b[3 * nb], b[4 * nb], b[5 * nb], b[6 * nb], b[7 * nb],
                b[8 * nb], t->b_omega_plus[k], t->b_omega_minus[k], t->b_omega_bulk[k],
                r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]);
        for (int d = 0; d < 9; ++d) o[t->bdest[d * nb + k]] = r[d];
    }
    static const REAL rest[9] = {4.0 / 9.0, 1.0 / 9.0, 1.0 / 9.0, 1.0 / 9.0, 1.0 / 9.0,
                                 1.0 / 36.0, 1.0 / 36.0, 1.0 / 36.0, 1.0 / 36.0};
    for (int64_t k = 0; k < t->len_solid_node; ++k)
        for (int d = 0; d < 9; ++d) o[d * xy + t->solid_node[k]] = rest[d];
}

/* Advance B flows n_steps steps, flow by flow (one flow's two buffers stay in cache).
 * f_in (B, 9, X, Y) is not written; the steps alternate between buf_a and buf_b.
 * strength (B) is relaxed toward command each step: q += blend (command - q).
 * Writes forces (B, n_steps, 2) and applied strengths (B, n_steps); returns 0 if the
 * final populations are in buf_a, 1 if in buf_b. */
int64_t CAT(lbm_advance, SUFFIX)(const Tables *t, int64_t batch, int64_t n_steps, const REAL *f_in, REAL *buf_a,
                                 REAL *buf_b, REAL *strength, const REAL *command, REAL blend, REAL *forces,
                                 REAL *strengths) {
    const int64_t size = 9 * t->nx * t->ny;
    for (int64_t b = 0; b < batch; ++b) {
        const REAL *src = f_in + b * size;
        REAL q = strength[b];
        for (int64_t k = 0; k < n_steps; ++k) {
            REAL *dst = (k % 2 == 0 ? buf_a : buf_b) + b * size;
            q = q + blend * (command[b] - q);
            step_flow(t, src, dst, q, forces + 2 * (b * n_steps + k));
            strengths[b * n_steps + k] = q;
            src = dst;
        }
        strength[b] = q;
    }
    return (n_steps - 1) % 2;
}

/* ---------------------------------------------------------------------------------------------
 * Refined grids (afc_graph/solver/refined.py, interface.py): blocks, finest first, each with its own
 * Tables; one flow's populations are the blocks' (9, X, Y) arrays one after the other. Coupling k
 * joins block k (fine, ghost column on its right) and block k + 1 (coarse, ghost column on its
 * left); every index in it is flat in the (9, X, Y) array of the block it addresses. Entries of the
 * two fine sub-steps are stored one after the other: the first n_*0 belong to sub-step 0.
 */
typedef struct {
    int64_t n_into0, n_into;         /* fine ghost populations from the coarse first column */
    const int64_t *into_to;          /* (n_into) in the fine block */
    const int64_t *into_tap;         /* (3 n_into) in the coarse block: the reconstruction's taps */
    const REAL *into_w;              /* (3 n_into) their weights */
    int64_t n_corner0, n_corner;     /* corner populations exchanged inside the fine block */
    const int64_t *corner_to, *corner_src;
    int64_t n_gather0, n_gather;     /* fine populations leaving into the coarse ghost column */
    const int64_t *gather_src;       /* in the fine block */
    const int64_t *gather_to;        /* in the coarse block */
    int64_t n_slots;
    const int64_t *slots;            /* the coarse ghost populations that the gathers fill */
} Coupling;

typedef struct {
    const Tables *const *tables;
    const Coupling *const *coupling;
    REAL *cur[8], *other[8];
    REAL q, cmd, blend, force[2];
    int64_t steps0;                  /* finest steps so far in this solver step */
} Refined;

static void refined_step(Refined *r, int64_t lv) {
    if (lv > 0) {
        const Coupling *c = r->coupling[lv - 1];
        REAL *coarse = r->cur[lv];
        for (int64_t s = 0; s < c->n_slots; ++s) coarse[c->slots[s]] = 0;
        for (int sub = 0; sub < 2; ++sub) {
            REAL *fine = r->cur[lv - 1];
            const int64_t i0 = sub ? c->n_into0 : 0, i1 = sub ? c->n_into : c->n_into0;
            for (int64_t e = i0; e < i1; ++e) {
                const int64_t *tap = c->into_tap + 3 * e;
                const REAL *w = c->into_w + 3 * e;
                fine[c->into_to[e]] = w[0] * coarse[tap[0]] + w[1] * coarse[tap[1]] + w[2] * coarse[tap[2]];
            }
            const int64_t k0 = sub ? c->n_corner0 : 0, k1 = sub ? c->n_corner : c->n_corner0;
            for (int64_t e = k0; e < k1; ++e) fine[c->corner_to[e]] = fine[c->corner_src[e]];
            const int64_t g0 = sub ? c->n_gather0 : 0, g1 = sub ? c->n_gather : c->n_gather0;
            for (int64_t e = g0; e < g1; ++e) coarse[c->gather_to[e]] += (REAL)0.25 * fine[c->gather_src[e]];
            refined_step(r, lv - 1);
        }
    }
    REAL *src = r->cur[lv], *dst = r->other[lv];
    if (lv == 0) {
        REAL force[2];
        r->q = r->q + r->blend * (r->cmd - r->q);
        step_flow(r->tables[0], src, dst, r->q, force);
        r->force[0] += force[0];
        r->force[1] += force[1];
        r->steps0 += 1;
    } else {
        REAL unused[2];
        step_flow(r->tables[lv], src, dst, 0, unused);
    }
    r->cur[lv] = dst;
    r->other[lv] = src;
}

/* Advance B flows n_steps steps of the coarsest block (2^(levels-1) steps of the finest), flow by
 * flow. f_in (B, S) is not written; the result is in buf_a, buf_b is scratch (both (B, S)).
 * offsets (levels): where each block starts in a flow's S populations. Forces (B, n_steps, 2) are
 * the mean over the finest steps of each solver step, strengths (B, n_steps) the last applied. */
void CAT(lbm_refined_advance, SUFFIX)(const Tables *const *tables, const Coupling *const *coupling, int64_t levels,
                                      const int64_t *offsets, int64_t size, int64_t batch, int64_t n_steps,
                                      const REAL *f_in, REAL *buf_a, REAL *buf_b, REAL *strength,
                                      const REAL *command, REAL blend, REAL *forces, REAL *strengths) {
    for (int64_t b = 0; b < batch; ++b) {
        REAL *a = buf_a + b * size, *o = buf_b + b * size;
        const REAL *in = f_in + b * size;
        for (int64_t i = 0; i < size; ++i) a[i] = in[i];
        Refined r = {tables, coupling, {0}, {0}, strength[b], command[b], blend, {0, 0}, 0};
        for (int64_t lv = 0; lv < levels; ++lv) {
            r.cur[lv] = a + offsets[lv];
            r.other[lv] = o + offsets[lv];
        }
        for (int64_t k = 0; k < n_steps; ++k) {
            r.force[0] = r.force[1] = 0;
            r.steps0 = 0;
            refined_step(&r, levels - 1);
            forces[2 * (b * n_steps + k)] = r.force[0] / (REAL)r.steps0;
            forces[2 * (b * n_steps + k) + 1] = r.force[1] / (REAL)r.steps0;
            strengths[b * n_steps + k] = r.q;
        }
        for (int64_t lv = 0; lv < levels; ++lv) {  /* every block's result into buf_a */
            if (r.cur[lv] != a + offsets[lv]) {
                const int64_t n = (lv + 1 < levels ? offsets[lv + 1] : size) - offsets[lv];
                for (int64_t i = 0; i < n; ++i) a[offsets[lv] + i] = r.cur[lv][i];
            }
        }
        strength[b] = r.q;
    }
}
