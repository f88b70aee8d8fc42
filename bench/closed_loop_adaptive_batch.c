/* The seed's adaptive closed loop (built-in scenario "seed-adaptive"), many runs advanced
   side by side as in bench/closed_loop_batch.c: structure of arrays (state component j of
   run r at s[j][r]), the inner loop over the runs at every RK4 stage. The speed floor of
   hand-written C for the adaptive law.
   Plant Eqs. (21)-(25) through the plant matrices (core.vehicle.plant_matrices); the law is
   core.controllers.ad_command / ad_state_rate / ad_post_step with the scenario's parameters:
   Lyapunov variant (cp[31] = 0: Y1 multiplied by cos psi), ideal accelerations from the
   plant (cp[28] = 0), the two state-variable filters integrated anyway (ad_state_rate always
   integrates them), projection of the estimate rates onto the box [lo, hi] and the clamp
   after each step. Rudder limit inf (the min/max is kept), no rate limit, noise,
   disturbances, drag, variation or current (their zero terms are left out). The reference
   (sums of sines) is evaluated once per stage time, shared by all runs.
   Arithmetic in the order of the numba kernels (core.sim._steps), so run 0 agrees with
   auvtrack's run of b.spread(b.scenario('seed-adaptive', T), n)[0].
   The runs differ in their initial heading (30 deg + 0.01 deg * (r mod 2000)).
   Usage: closed_loop_adaptive_batch DT N_STEPS N_RUNS REPEATS -> "y0 psi0 ns_per_run_step"
   (CPU time; y, psi of run 0 at the end). Build: gcc -O3 -o ... closed_loop_adaptive_batch.c -lm */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* Truth coefficients (core.vehicle layout): m Iz xG Yvd Yrd Nvd Nrd Yv Yr Nv Nr Yds Ydb Nds Ndb u */
static const double C_[16] = {0.0358, 0.0022, 0.0014, -0.0343, -0.00178, -0.00178, -0.00047,
                              -0.107, 0.01187, -0.00769, -0.0039, 0.01241, 0.01241, -0.0047,
                              0.0035, 1.0};
/* Law parameters cp: lam1 lam2 phi1 phi2, gamma1..8, lo1..8, hi1..8, acc source, wf, zf, law */
static const double CP[32] = {
    10.0, 15.0, 100.0, 100.0,
    0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01,
    0.21878324993612538, 0.2742350779269274, -3.5083624535681284, 0.026266464888661772,
    -6.575592062656001, 0.5879728189304453, -3.5603724376486316, 0.04101360429236846,
    4.156881748786383, 5.210466480611621, -0.1846506554509541, 0.49906283288457376,
    -0.3460837927713684, 11.171483559678462, -0.18738802303413846, 0.7792584815550008,
    0.0, 50.0, 0.7071067811865476, 0.0};
/* Initial estimates p1..p8 (cs0[0:8]; cs0[8:12], the filters, follow from the initial state) */
static const double P0[8] = {2.1878324993612543, 2.7423507792692745, -1.8465065545095414,
                             0.2626646488866178, -3.4608379277136847, 5.879728189304454,
                             -1.873880230341385, 0.41013604292368466};
/* Reference: channel (y, psi), one sine each: amplitude, frequency, phase */
static const double SIN_[2][3] = {{2.0, 0.3, 0.0}, {1.0, 0.2, 1.5707963267948966}};
static const double ACT_LIMIT = INFINITY;
#define MIN(a, b) ((a) < (b) ? (a) : (b))  /* python min/max of floats (no NaN here) */
#define MAX(a, b) ((a) > (b) ? (a) : (b))

enum { NP = 5, NZ = 12, NS = NP + NZ };  /* x y psi v r | p1..p8 zy zyd zpsi zpsid */
static double a11, a12, a21, a22, b11, b12, b21, b22, U;

static void reference(double t, double *ref) {
    for (int ch = 0; ch < 2; ch++) {
        double q = 0.0, dq = 0.0, ddq = 0.0;
        double a = SIN_[ch][0], w = SIN_[ch][1], arg = w * t + SIN_[ch][2];
        double sa = sin(arg), ca = cos(arg);
        q += a * sa;
        dq += a * w * ca;
        ddq -= a * w * w * sa;
        ref[3 * ch] = q; ref[3 * ch + 1] = dq; ref[3 * ch + 2] = ddq;
    }
}

static void rhs(int nr, const double *ref, double *restrict const *s, double *restrict *ds) {
    const double u = U, lam1 = CP[0], lam2 = CP[1], phi1 = CP[2], phi2 = CP[3];
    const double wf = CP[29], zf = CP[30];
    const double lim = ACT_LIMIT;
    for (int r = 0; r < nr; r++) {
        double y = s[1][r], psi = s[2][r], v = s[3][r], rr = s[4][r];
        double p0 = s[5][r], p1 = s[6][r], p2 = s[7][r], p3 = s[8][r];
        double p4 = s[9][r], p5 = s[10][r], p6 = s[11][r], p7 = s[12][r];
        double c = cos(psi), sn = sin(psi);
        double ydot = u * sn + v * c;                 /* measure */
        double ey = y - ref[0], eyd = ydot - ref[1], ep = psi - ref[3], epd = rr - ref[4];
        /* ad_command: servo of §3.2, Eqs. (34)-(35) with the estimates */
        double mu = ref[2] - 2.0 * lam1 * eyd - lam1 * lam1 * ey;
        double nu = ref[5] - 2.0 * lam2 * epd - lam2 * lam2 * ep;
        double x = (mu + v * rr * sn) / c;
        double cs_ = p0 * x + p1 * v + p2 * rr - p3 * nu;
        double cb_ = -p4 * x + p5 * v + p6 * rr + p7 * nu;
        double st = MIN(lim, MAX(-lim, cs_)), bw = MIN(lim, MAX(-lim, cb_));
        /* plant_rhs, Eqs. (21)-(25) */
        double uv = u * v, ur = u * rr, u2 = u * u;
        double vdot = a11 * uv + a12 * ur + (b11 * st + b12 * bw) * u2;
        double rdot = a21 * uv + a22 * ur + (b21 * st + b22 * bw) * u2;
        ds[0][r] = u * c - v * sn;
        ds[1][r] = ydot;
        ds[2][r] = rr;
        ds[3][r] = vdot;
        ds[4][r] = rdot;
        double ydd = ur * c + vdot * c - v * rr * sn, psidd = rdot;
        /* ad_state_rate: filters, then Eq. (10) with D = diag(cos psi, 1) */
        double zy = s[13][r], zyd = s[14][r], zp = s[15][r], zpd = s[16][r];
        ds[13][r] = zyd;
        ds[14][r] = wf * wf * (y - zy) - 2.0 * zf * wf * zyd;
        ds[15][r] = zpd;
        ds[16][r] = wf * wf * (psi - zp) - 2.0 * zf * wf * zpd;
        double y1 = eyd + phi1 * ey, y2 = epd + phi2 * ep;
        y1 *= c;
        double det = p0 * p7 - p3 * p4;
        double z1 = (p7 * y1 + p4 * y2) / det, z2 = (p3 * y1 + p0 * y2) / det;
        double xa = (ydd + v * rr * sn) / c;
        double w[8] = {-xa * z1, -v * z1, -rr * z1, psidd * z1, xa * z2, -v * z2, -rr * z2,
                       -psidd * z2};
        for (int i = 0; i < 8; i++) {
            double rate = CP[4 + i] * w[i], p = s[5 + i][r];
            if ((p >= CP[20 + i] && rate > 0.0) || (p <= CP[12 + i] && rate < 0.0)) rate = 0.0;
            ds[5 + i][r] = rate;
        }
    }
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s DT N_STEPS N_RUNS REPEATS\n", argv[0]);
        return 2;
    }
    double dt = atof(argv[1]);
    long n = atol(argv[2]), reps = atol(argv[4]);
    int nr = atoi(argv[3]);
    /* core.vehicle.plant_matrices */
    const double m = C_[0], Iz = C_[1], xG = C_[2];
    double m11 = m - C_[3], m12 = m * xG - C_[4], m21 = m * xG - C_[5], m22 = Iz - C_[6];
    double dm = m11 * m22 - m12 * m21;
    double i11 = m22 / dm, i12 = -m12 / dm, i21 = -m21 / dm, i22 = m11 / dm;
    double f11 = C_[7], f12 = C_[8] - m, f21 = C_[9], f22 = C_[10] - m * xG;
    a11 = i11 * f11 + i12 * f21; a12 = i11 * f12 + i12 * f22;
    a21 = i21 * f11 + i22 * f21; a22 = i21 * f12 + i22 * f22;
    b11 = i11 * C_[11] + i12 * C_[13]; b12 = i11 * C_[12] + i12 * C_[14];
    b21 = i21 * C_[11] + i22 * C_[13]; b22 = i21 * C_[12] + i22 * C_[14];
    U = C_[15];
    double *s[NS], *k1[NS], *k2[NS], *k3[NS], *k4[NS], *w[NS];
    for (int j = 0; j < NS; j++) {
        s[j] = malloc(nr * sizeof(double)); k1[j] = malloc(nr * sizeof(double));
        k2[j] = malloc(nr * sizeof(double)); k3[j] = malloc(nr * sizeof(double));
        k4[j] = malloc(nr * sizeof(double)); w[j] = malloc(nr * sizeof(double));
    }
    double lag = 2.0 * CP[30] / CP[29];
    double hdt = 0.5 * dt, ref[6];
    struct timespec t0, t1;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
    for (long rep = 0; rep < reps; rep++) {
        for (int r = 0; r < nr; r++) {
            double psi0 = (30.0 + 0.01 * (r % 2000)) * (M_PI / 180.0);  /* math.radians */
            double ydot0 = U * sin(psi0) + 0.0 * cos(psi0);
            s[0][r] = 0; s[1][r] = 0; s[2][r] = psi0; s[3][r] = 0; s[4][r] = 0;
            for (int i = 0; i < 8; i++) s[5 + i][r] = P0[i];
            s[13][r] = 0.0 - lag * ydot0; s[14][r] = ydot0;
            s[15][r] = psi0 - lag * 0.0; s[16][r] = 0.0;
        }
        for (long i = 0; i < n; i++) {
            double t = i * dt;
            reference(t, ref);
            rhs(nr, ref, s, k1);
            for (int j = 0; j < NS; j++) for (int r = 0; r < nr; r++) w[j][r] = s[j][r] + hdt * k1[j][r];
            reference(t + hdt, ref);
            rhs(nr, ref, w, k2);
            for (int j = 0; j < NS; j++) for (int r = 0; r < nr; r++) w[j][r] = s[j][r] + hdt * k2[j][r];
            rhs(nr, ref, w, k3);
            for (int j = 0; j < NS; j++) for (int r = 0; r < nr; r++) w[j][r] = s[j][r] + dt * k3[j][r];
            reference(t + dt, ref);
            rhs(nr, ref, w, k4);
            for (int j = 0; j < NS; j++) for (int r = 0; r < nr; r++)
                s[j][r] += dt / 6.0 * (k1[j][r] + 2.0 * k2[j][r] + 2.0 * k3[j][r] + k4[j][r]);
            for (int k = 0; k < 8; k++) for (int r = 0; r < nr; r++)  /* ad_post_step */
                s[5 + k][r] = MIN(CP[20 + k], MAX(CP[12 + k], s[5 + k][r]));
        }
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
    double sec = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
    printf("%.17g %.17g %.3f\n", s[1][0], s[2][0], 1e9 * sec / ((double)n * reps * nr));
    return 0;
}
