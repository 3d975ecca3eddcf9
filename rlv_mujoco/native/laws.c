/* The per-step force laws of docs/model.md as native MuJoCo callbacks.
 *
 * The same laws as rlv_mujoco/forces.py (scalar_damper_law, scalar_contact_law,
 * scalar_stick_slip), the same ground as terrain.TerrainGrid and the same stepping as
 * landing._Stepper, in C: MuJoCo's Python bindings install a ctypes function pointer as
 * mjcb_control / mjcb_act_bias without taking the GIL, so a landing costs little more than
 * MuJoCo's own stepping. Tests check that both implementations give the same trajectory.
 *
 * No MuJoCo header is needed: landing.py hands over pointers to the MjData arrays it reads and
 * writes (they stay put for the life of an MjData). The ground distance is worked out here, not by
 * MuJoCo's collision: a plane is one dot product, a height field an exact search of its triangles
 * near the point. The callbacks are process-global like MuJoCo's own; landing.py installs them
 * for one run under a lock.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define MAX_LEGS 8
#define BODY_POINTS 2 /* the hull's bottom and top rims */
#define MAX_POINTS (MAX_LEGS + BODY_POINTS)
#define MAX_ACTUATORS 64
#define RIM_BLEND 0.01 /* sin(tilt) below which a rim's contact point moves toward its centre */

typedef struct {
    /* damper */
    double air_area, p0, v0, gamma, p_atm, min_volume, oil_comp, oil_ext, seal0, seal_v;
    double stroke_limit, stop_stiffness, preload, lock_length;
    /* contact */
    double stiffness, exponent, damping, depth, mu_static, mu_dynamic, v_static, v_dynamic;
    double stick_stiffness, stick_damping, pad_radius, hull_radius, hull_half_length;
    /* the hull's rims: the same IMPACT form, stiff and well damped (forces.hull_contact) */
    double hull_stiffness, hull_exponent, hull_damping, hull_depth, dt;
    /* ground frame to world: x = origin + rot x_local (rot row-major); local z is up */
    double ground_origin[3], ground_rot[9];
    /* height field in the ground frame (heights NULL: a plane, z_local = 0) */
    double half_x, half_y, cell_x, cell_y, h_max;
    const double *heights;
    int nrow, ncol;
    int nq, nv, legs, steps, k, root, body;
    int shells[MAX_LEGS], sites_c[MAX_LEGS];
    int act_leg[MAX_ACTUATORS];
    int hard_sites[3 * MAX_LEGS]; /* sites A0.., B0.., C0.. */
    /* MjData arrays */
    double *qpos, *qvel, *ten_length, *ten_velocity, *site_xpos, *cvel, *subtree_com, *xfrc, *xipos, *xmat;
    /* records, one row per step; rec_sites (world A, B, C) may be NULL: not recorded */
    double *rec_qpos, *rec_qvel, *rec_length, *rec_rate, *rec_strut, *rec_distance, *rec_contact;
    double *rec_sites;
    double current[MAX_LEGS];
    double bristle[3 * MAX_POINTS]; /* stick-state deflection of each contact point, world */
    int engaged[MAX_POINTS];
    double contact_dissipated; /* work of contact damping and friction, J */
    /* a hull point's contact work, settled a step late (landing._Stepper._settle): pending flag,
     * normal force less spring, penetration rate, friction power, normal and friction force */
    int pending[BODY_POINTS];
    double pending_excess[BODY_POINTS], pending_rate[BODY_POINTS], pending_power[BODY_POINTS];
    double pending_normal[3 * BODY_POINTS], pending_force[3 * BODY_POINTS];
    /* the verdict's support (landing_result.Judge) every support_every-th record, NULL: not kept:
     * each pad's C and the vehicle's centre of mass (world), as MuJoCo computed them this step */
    double *rec_support;
    int support_every;
} rlv_state;

static rlv_state *state = NULL;

void rlv_bind(rlv_state *s) { state = s; }

/* landing.py checks its ctypes mirror of rlv_state against this */
size_t rlv_state_size(void) { return sizeof(rlv_state); }

/* A metering pin (forces.scalar_orifice_coefficient): the compression orifice area piecewise
 * linear in stroke through `points` points, constant past the ends. Bound beside rlv_state, NULL
 * without a pin (the orifice is then orifice_comp, s->oil_comp). */
typedef struct {
    int points;
    const double *stroke, *area;
    double numerator, cd; /* rho * oil_area^3, discharge coefficient */
    double square;        /* 2.0, read at run time: see compression_coefficient */
} rlv_pin;

static const rlv_pin *pin = NULL;

void rlv_bind_pin(const rlv_pin *p) { pin = p; }

static double compression_coefficient(const rlv_state *s, double stroke) {
    if (pin == NULL) return s->oil_comp;
    int lo = 0, hi = pin->points; /* bisect_right: stroke[lo - 1] <= stroke < stroke[lo] */
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (stroke < pin->stroke[mid]) hi = mid; else lo = mid + 1;
    }
    double area;
    if (lo == 0) area = pin->area[0];
    else if (lo >= pin->points) area = pin->area[pin->points - 1];
    else area = pin->area[lo - 1] + (pin->area[lo] - pin->area[lo - 1])
                * ((stroke - pin->stroke[lo - 1]) / (pin->stroke[lo] - pin->stroke[lo - 1]));
    /* libm's pow, as Python's ** (which made oil_comp): with a constant exponent the compiler
     * would write x * x, which differs from pow(x, 2) in the last bit for about one area in a
     * thousand, and a pin of constant area would no longer give orifice_comp's landing exactly. */
    double effective = pin->cd * area;
    return pin->numerator / (2.0 * pow(effective, pin->square));
}

static double damper_force(const rlv_state *s, double stroke, double rate) {
    double force;
    if (stroke > 0.0) {
        double volume = s->v0 - s->air_area * stroke;
        if (volume < s->min_volume) volume = s->min_volume;
        force = s->air_area * (s->p0 * pow(s->v0 / volume, s->gamma) - s->p_atm);
        if (stroke > s->stroke_limit) force += s->stop_stiffness * (stroke - s->stroke_limit);
    } else {
        force = s->preload + s->stop_stiffness * stroke;
    }
    return force + (rate >= 0.0 ? compression_coefficient(s, stroke) : s->oil_ext) * rate * fabs(rate)
           + s->seal0 * tanh(rate / s->seal_v);
}

/* IMPACT normal force and the friction coefficient while slipping (forces.scalar_contact_law):
 * the footpads' constants, or with `hull` the hull rims' (stiffness, exponent, damping, depth);
 * `spring` is the law's elastic part k q^e (computed once: pow is a third of the laws' cost). */
static void contact_law(const rlv_state *s, int hull, double q, double rate, double slip,
                        double *normal, double *mu, double *spring) {
    double stiffness = hull ? s->hull_stiffness : s->stiffness, exponent = hull ? s->hull_exponent : s->exponent;
    double damping = hull ? s->hull_damping : s->damping, depth = hull ? s->hull_depth : s->depth;
    double u = q / depth;
    if (u > 1.0) u = 1.0;
    *spring = stiffness * pow(q, exponent); /* k q^e, also the contact work's stored part */
    double f = *spring + damping * u * u * (3.0 - 2.0 * u) * rate;
    *normal = f < 0.0 ? 0.0 : f;
    if (slip <= s->v_static) {
        *mu = s->mu_static;
    } else if (slip < s->v_dynamic) {
        u = (slip - s->v_static) / (s->v_dynamic - s->v_static);
        *mu = s->mu_static + (s->mu_dynamic - s->mu_static) * u * u * (3.0 - 2.0 * u);
    } else {
        *mu = s->mu_dynamic;
    }
}

/* --- the ground: terrain.TerrainGrid.distance, operation for operation --------------------- */

static const double *closest_on_triangle(const double p[3], const double a[3], const double b[3],
                                         const double c[3], double out[3]) {
    double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double ap[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
    double d1 = ab[0] * ap[0] + ab[1] * ap[1] + ab[2] * ap[2];
    double d2 = ac[0] * ap[0] + ac[1] * ap[1] + ac[2] * ap[2];
    if (d1 <= 0.0 && d2 <= 0.0) return a;
    double bp[3] = {p[0] - b[0], p[1] - b[1], p[2] - b[2]};
    double d3 = ab[0] * bp[0] + ab[1] * bp[1] + ab[2] * bp[2];
    double d4 = ac[0] * bp[0] + ac[1] * bp[1] + ac[2] * bp[2];
    if (d3 >= 0.0 && d4 <= d3) return b;
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        double v = d1 / (d1 - d3);
        for (int j = 0; j < 3; j++) out[j] = a[j] + v * ab[j];
        return out;
    }
    double cp[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
    double d5 = ab[0] * cp[0] + ab[1] * cp[1] + ab[2] * cp[2];
    double d6 = ac[0] * cp[0] + ac[1] * cp[1] + ac[2] * cp[2];
    if (d6 >= 0.0 && d5 <= d6) return c;
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        double w = d2 / (d2 - d6);
        for (int j = 0; j < 3; j++) out[j] = a[j] + w * ac[j];
        return out;
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0) {
        double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int j = 0; j < 3; j++) out[j] = b[j] + w * (c[j] - b[j]);
        return out;
    }
    double denom = 1.0 / (va + vb + vc);
    double v = vb * denom, w = vc * denom;
    for (int j = 0; j < 3; j++) out[j] = a[j] + ab[j] * v + ac[j] * w;
    return out;
}

static void unit_normal(const double a[3], const double b[3], const double c[3], double n[3]) {
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    n[0] = u[1] * v[2] - u[2] * v[1];
    n[1] = u[2] * v[0] - u[0] * v[2];
    n[2] = u[0] * v[1] - u[1] * v[0];
    double norm = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    n[0] /= norm; n[1] /= norm; n[2] /= norm;
}

static int grid_index(double value, double half, double spacing, int cells) {
    int i = (int)floor((value + half) / spacing);
    if (i < 0) i = 0;
    if (i > cells - 2) i = cells - 2;
    return i;
}

#define H(r, c) (s->heights[(size_t)(r) * s->ncol + (c)])

/* Signed distance from a ground-frame point to the height field and the outward normal there:
 * exact wherever it is below `reach`, an upper bound (the height above the surface) farther. */
static double surface_distance(const rlv_state *s, const double p[3], double reach, double n[3]) {
    double gx = (p[0] + s->half_x) / (2.0 * s->half_x) * (s->ncol - 1);
    double gy = (p[1] + s->half_y) / (2.0 * s->half_y) * (s->nrow - 1);
    gx = fmin(fmax(gx, 0.0), s->ncol - 1.0);
    gy = fmin(fmax(gy, 0.0), s->nrow - 1.0);
    int c = (int)floor(gx), r = (int)floor(gy);
    if (c > s->ncol - 2) c = s->ncol - 2;
    if (r > s->nrow - 2) r = s->nrow - 2;
    double u = gx - c, v = gy - r, h;
    double h00 = H(r, c), h01 = H(r, c + 1), h10 = H(r + 1, c), h11 = H(r + 1, c + 1);
    if (u >= v) h = h00 + (h01 - h00) * u + (h11 - h01) * v;
    else h = h00 + (h11 - h10) * u + (h10 - h00) * v;
    double g0 = p[2] - h;
    if (p[2] - reach > s->h_max) { n[0] = 0.0; n[1] = 0.0; n[2] = 1.0; return g0; }
    double rho = g0 >= 0.0 ? fmin(g0, reach) : -g0;
    double dx = s->cell_x, dy = s->cell_y, hx = s->half_x, hy = s->half_y;
    int c0 = grid_index(p[0] - rho, hx, dx, s->ncol), c1 = grid_index(p[0] + rho, hx, dx, s->ncol);
    int r0 = grid_index(p[1] - rho, hy, dy, s->nrow), r1 = grid_index(p[1] + rho, hy, dy, s->nrow);
    double best = g0 * g0, nearest[3] = {p[0], p[1], h}, face[3][3], scratch[3];
    int found = 0;
    for (int row = r0; row <= r1; row++) {
        double y0 = -hy + row * dy, y1 = y0 + dy;
        double gap_y = fmax(fmax(y0 - p[1], p[1] - y1), 0.0);
        for (int col = c0; col <= c1; col++) {
            double x0 = -hx + col * dx, x1 = x0 + dx;
            double gap_x = fmax(fmax(x0 - p[0], p[0] - x1), 0.0);
            double za = H(row, col), zb = H(row, col + 1), zc = H(row + 1, col + 1), zd = H(row + 1, col);
            double lo = fmin(fmin(za, zb), fmin(zc, zd)), hi = fmax(fmax(za, zb), fmax(zc, zd));
            double gap_z = fmax(fmax(lo - p[2], p[2] - hi), 0.0);
            if (gap_x * gap_x + gap_y * gap_y + gap_z * gap_z >= best) continue;
            double a[3] = {x0, y0, za}, b[3] = {x1, y0, zb}, cc[3] = {x1, y1, zc}, d[3] = {x0, y1, zd};
            const double *tri[2][3] = {{a, b, cc}, {a, cc, d}};
            for (int t = 0; t < 2; t++) {
                const double *q = closest_on_triangle(p, tri[t][0], tri[t][1], tri[t][2], scratch);
                double ex = p[0] - q[0], ey = p[1] - q[1], ez = p[2] - q[2];
                double d2 = ex * ex + ey * ey + ez * ez;
                if (d2 < best) {
                    best = d2;
                    memcpy(nearest, q, sizeof nearest);
                    for (int j = 0; j < 3; j++) memcpy(face[j], tri[t][j], sizeof face[j]);
                    found = 1;
                }
            }
        }
    }
    double dist = sqrt(best);
    if (dist > 1e-12) {
        double sign = g0 >= 0.0 ? 1.0 : -1.0;
        for (int j = 0; j < 3; j++) n[j] = sign * (p[j] - nearest[j]) / dist;
    } else if (found) {
        unit_normal(face[0], face[1], face[2], n);
    } else {
        double x0 = -hx + c * dx, y0 = -hy + r * dy;
        double a[3] = {x0, y0, H(r, c)}, cc[3] = {x0 + dx, y0 + dy, H(r + 1, c + 1)};
        double b[3] = {x0 + dx, y0, H(r, c + 1)}, d[3] = {x0, y0 + dy, H(r + 1, c)};
        if (u >= v) unit_normal(a, b, cc, n);
        else unit_normal(a, cc, d, n);
    }
    return g0 >= 0.0 ? dist : -dist;
}

/* Distance from a world point to the ground less `radius` (negative: penetrating) and the
 * ground's outward unit normal there (world). */
static double ground_distance(const rlv_state *s, const double p[3], double radius, double n[3]) {
    const double *o = s->ground_origin, *R = s->ground_rot;
    double d[3] = {p[0] - o[0], p[1] - o[1], p[2] - o[2]};
    if (s->heights == NULL) {
        n[0] = R[2]; n[1] = R[5]; n[2] = R[8];
        return d[0] * n[0] + d[1] * n[1] + d[2] * n[2] - radius;
    }
    double local[3], nl[3];
    for (int j = 0; j < 3; j++) local[j] = R[j] * d[0] + R[3 + j] * d[1] + R[6 + j] * d[2];
    double dist = surface_distance(s, local, radius, nl);
    for (int i = 0; i < 3; i++) n[i] = R[3 * i] * nl[0] + R[3 * i + 1] * nl[1] + R[3 * i + 2] * nl[2];
    return dist - radius;
}

/* The lowest point (along the ground's up) of the hull's rim circle at end centre e, axis k. */
static void rim_point(const rlv_state *s, const double e[3], const double k[3], double out[3]) {
    const double *R = s->ground_rot;
    double up[3] = {R[2], R[5], R[8]};
    double along = up[0] * k[0] + up[1] * k[1] + up[2] * k[2];
    double w[3] = {up[0] - along * k[0], up[1] - along * k[1], up[2] - along * k[2]};
    double size = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double scale = s->hull_radius / (size > RIM_BLEND ? size : RIM_BLEND);
    for (int j = 0; j < 3; j++) out[j] = e[j] - scale * w[j];
}

/* --- contact -------------------------------------------------------------------------------- */

/* Ground force (world) on contact point i at p with velocity v: IMPACT along the normal (the
 * pads' law for i < legs, the hull's for its rims), the stick state tangentially
 * (forces.scalar_stick_slip). */
static void point_contact(rlv_state *s, int i, double dist, const double n[3], const double v[3],
                          double force[3]) {
    double *d = s->bristle + 3 * i;
    if (dist >= 0.0) {
        force[0] = force[1] = force[2] = 0.0;
        d[0] = d[1] = d[2] = 0.0;
        s->engaged[i] = 0;
        return;
    }
    double vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
    double t[3] = {v[0] - vn * n[0], v[1] - vn * n[1], v[2] - vn * n[2]};
    double slip = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
    double q = -dist, q_rate = -vn, normal, mu, spring;
    int hull = i >= s->legs;
    contact_law(s, hull, q, q_rate, slip, &normal, &mu, &spring);
    if (s->engaged[i]) { /* the deflection follows the point over the last step, in the tangent plane */
        double dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
        for (int j = 0; j < 3; j++) d[j] = d[j] + (t[j] * s->dt - dn * n[j]);
    } else {
        d[0] = d[1] = d[2] = 0.0;
        s->engaged[i] = 1;
    }
    double f[3];
    for (int j = 0; j < 3; j++) f[j] = -s->stick_stiffness * d[j] - s->stick_damping * t[j];
    double size = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    if (size > s->mu_static * normal) {
        double ratio = mu * normal / size;
        for (int j = 0; j < 3; j++) {
            f[j] = ratio * f[j];
            d[j] = -f[j] / s->stick_stiffness;
        }
    }
    for (int j = 0; j < 3; j++) force[j] = normal * n[j] + f[j];
    if (s->k <= s->steps - 1) { /* not the final record: its force never acts */
        double power = f[0] * t[0] + f[1] * t[1] + f[2] * t[2];
        if (!hull) {
            s->contact_dissipated += ((normal - spring) * q_rate - power) * s->dt;
        } else { /* settled with the velocity the step moves the point at (settle) */
            int e = i - s->legs;
            s->pending[e] = 1;
            s->pending_excess[e] = normal - spring;
            s->pending_rate[e] = q_rate;
            s->pending_power[e] = power;
            memcpy(s->pending_normal + 3 * e, n, sizeof(double) * 3);
            memcpy(s->pending_force + 3 * e, f, sizeof(double) * 3);
        }
    }
}

/* The contact work hull point e's force of the last step dissipated, with the point's velocity
 * now (landing._Stepper._settle): damping and friction at the mean of the velocities at the
 * step's two ends, as semi-implicit Euler changes the kinetic energy. */
static void settle(rlv_state *s, int e, const double v[3]) {
    const double *n = s->pending_normal + 3 * e, *f = s->pending_force + 3 * e;
    s->pending[e] = 0;
    double q_rate_end = -(v[0] * n[0] + v[1] * n[1] + v[2] * n[2]);
    double power_end = f[0] * v[0] + f[1] * v[1] + f[2] * v[2];
    s->contact_dissipated += (s->pending_excess[e] * (s->pending_rate[e] + q_rate_end)
                              - (s->pending_power[e] + power_end)) * (0.5 * s->dt);
}

static void point_velocity(const rlv_state *s, int bodyid, const double p[3], double v[3]) {
    const double *w = s->cvel + 6 * bodyid, *com = s->subtree_com + 3 * s->root;
    double r[3] = {p[0] - com[0], p[1] - com[1], p[2] - com[2]};
    v[0] = w[3] + w[1] * r[2] - w[2] * r[1];
    v[1] = w[4] + w[2] * r[0] - w[0] * r[2];
    v[2] = w[5] + w[0] * r[1] - w[1] * r[0];
}

void rlv_control(const void *m, void *d) {
    (void)m; (void)d;
    rlv_state *s = state;
    if (s == NULL || s->k > s->steps) return;
    int k = s->k, legs = s->legs, points = legs + BODY_POINTS;
    memcpy(s->rec_qpos + (size_t)k * s->nq, s->qpos, sizeof(double) * s->nq);
    memcpy(s->rec_qvel + (size_t)k * s->nv, s->qvel, sizeof(double) * s->nv);
    if (s->rec_sites != NULL) {
        double *sites = s->rec_sites + (size_t)k * 3 * legs * 3;
        for (int j = 0; j < 3 * legs; j++) memcpy(sites + 3 * j, s->site_xpos + 3 * s->hard_sites[j], sizeof(double) * 3);
    }
    if (s->rec_support != NULL && k % s->support_every == 0) {
        double *row = s->rec_support + (size_t)(k / s->support_every) * (legs + 1) * 3;
        for (int i = 0; i < legs; i++) memcpy(row + 3 * i, s->site_xpos + 3 * s->sites_c[i], sizeof(double) * 3);
        memcpy(row + 3 * legs, s->subtree_com + 3 * s->root, sizeof(double) * 3);
    }
    for (int i = 0; i < legs; i++) {
        double length = s->ten_length[i], rate = s->ten_velocity[i];
        s->rec_length[(size_t)k * legs + i] = length;
        s->rec_rate[(size_t)k * legs + i] = rate;
        s->current[i] = damper_force(s, s->lock_length - length, -rate);
        s->rec_strut[(size_t)k * legs + i] = s->current[i];
    }
    double *distance = s->rec_distance + (size_t)k * points;
    double *contact = s->rec_contact + (size_t)k * points * 3;
    double n[3], v[3];
    for (int i = 0; i < legs; i++) {
        const double *c = s->site_xpos + 3 * s->sites_c[i];
        distance[i] = ground_distance(s, c, s->pad_radius, n);
        if (distance[i] < 0.0) point_velocity(s, s->shells[i], c, v);
        point_contact(s, i, distance[i], n, v, contact + 3 * i);
        memcpy(s->xfrc + 6 * s->shells[i], contact + 3 * i, sizeof(double) * 3);
    }
    const double *x = s->xipos + 3 * s->body, *R = s->xmat + 9 * s->body;
    double axis[3] = {R[2], R[5], R[8]}, wrench[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    for (int e = 0; e < BODY_POINTS; e++) {
        double end[3], p[3], *f = contact + 3 * (legs + e);
        double side = e == 0 ? -s->hull_half_length : s->hull_half_length;
        for (int j = 0; j < 3; j++) end[j] = x[j] + side * axis[j];
        rim_point(s, end, axis, p);
        distance[legs + e] = ground_distance(s, p, 0.0, n);
        if (distance[legs + e] < 0.0 || s->pending[e]) point_velocity(s, s->body, p, v);
        if (s->pending[e]) settle(s, e, v);
        point_contact(s, legs + e, distance[legs + e], n, v, f);
        double r[3] = {p[0] - x[0], p[1] - x[1], p[2] - x[2]};
        wrench[0] += f[0]; wrench[1] += f[1]; wrench[2] += f[2];
        wrench[3] += r[1] * f[2] - r[2] * f[1];
        wrench[4] += r[2] * f[0] - r[0] * f[2];
        wrench[5] += r[0] * f[1] - r[1] * f[0];
    }
    memcpy(s->xfrc + 6 * s->body, wrench, sizeof wrench);
    s->k = k + 1;
}

double rlv_act_bias(const void *m, const void *d, int actuator) {
    (void)m; (void)d;
    rlv_state *s = state;
    if (s == NULL || actuator < 0 || actuator >= MAX_ACTUATORS || s->act_leg[actuator] < 0) return 0.0;
    return s->current[s->act_leg[actuator]];
}

/* Stored energy of the stick springs, J (landing.py adds it to the energy budget). */
double rlv_stick_energy(const rlv_state *s) {
    double energy = 0.0;
    for (int i = 0; i < s->legs + BODY_POINTS; i++) {
        const double *d = s->bristle + 3 * i;
        energy += 0.5 * s->stick_stiffness * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    }
    return energy;
}

/* An importable module, so setuptools builds this file for the platform like any extension;
 * landing.py loads it with ctypes by its path. */
static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_laws", "native force laws (ctypes)", -1, NULL};
PyMODINIT_FUNC PyInit__laws(void) { return PyModule_Create(&module); }
