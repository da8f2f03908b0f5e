/* Two injury metrics of a recorded drop, compiled (mrseat.physics.native): HIC and the DRI's peak.
 *
 * The sweep computes them for every drop; in numpy they cost as much as a third of the drop's integration.
 * Both mirror physics/injury.py, the reference they are tested against (tests/physics/test_native.py):
 *   mrs_hic       injury.hic: every window of 1..max_lag samples, trapezoid integral, (t2 - t1) mean^2.5
 *   mrs_dri_peak  injury.spine_compression_m's exact one-pole recursions, then the largest compression
 * Host code, not firmware: double precision, no heap (the caller gives the scratch), no recursion.
 */
#include <math.h>
#include <stdint.h>

#define MRS_OK 0
#define MRS_BAD_ARGUMENT 2

/* HIC of accel_g[0..n) sampled every dt_s: the largest (t2 - t1) * (mean over [t1, t2] in g)^2.5 over windows
 * of 1..max_lag samples. scratch (n + max_lag + 1 doubles) holds the running trapezoid integral (g s, as scipy's
 * cumulative_trapezoid forms it) and the largest rise of each window length: for one length the score rises
 * with the mean, so only that largest rise is raised to the power. The start sample is the outer loop so the
 * inner one, over lengths, has no carried dependency (the compiler vectorises it). */
int32_t mrs_hic(const double *accel_g, int32_t n, double dt_s, int32_t max_lag, double *scratch, double *hic)
{
    if (accel_g == 0 || scratch == 0 || hic == 0 || n < 1 || max_lag < 0 || max_lag > n - 1 || !(dt_s > 0.0))
        return MRS_BAD_ARGUMENT;
    double *velocity = scratch;
    double *rise = scratch + n; /* rise[lag], lag = 1..max_lag */
    velocity[0] = 0.0;
    for (int32_t k = 1; k < n; ++k)
        velocity[k] = velocity[k - 1] + dt_s * (accel_g[k - 1] + accel_g[k]) / 2.0;
    for (int32_t lag = 0; lag <= max_lag; ++lag)
        rise[lag] = -INFINITY;
    for (int32_t i = 0; i < n - 1; ++i) {
        const double start = velocity[i];
        const double *after = velocity + i;
        const int32_t lags = max_lag < n - 1 - i ? max_lag : n - 1 - i;
        for (int32_t lag = 1; lag <= lags; ++lag) {
            double r = after[lag] - start;
            rise[lag] = r > rise[lag] ? r : rise[lag];
        }
    }
    double best = 0.0;
    for (int32_t lag = 1; lag <= max_lag; ++lag) {
        double width_s = (double)lag * dt_s;
        double mean_g = rise[lag] / width_s;
        double score = width_s * pow(mean_g > 0.0 ? mean_g : 0.0, 2.5);
        best = score > best ? score : best;
    }
    *hic = best;
    return MRS_OK;
}

/* The largest spine compression (m) of the DRI model under accel_ms2[0..n), at rest at the first sample.
 * mode holds one pole of the pair as injury.dri_modes gives it, re and im of each: the decay per sample, the
 * weights of the new and the old sample of the varying part (a - a[0]) and the weight of the constant a[0]
 * applied from rest.
 * The other pole is its conjugate, so for a real input the compression is twice the real part of this one's
 * (lfilter's direct form II transposed, as scipy steps it). */
int32_t mrs_dri_peak(const double *accel_ms2, int32_t n, const double *mode, double *peak_m)
{
    if (accel_ms2 == 0 || mode == 0 || peak_m == 0 || n < 1)
        return MRS_BAD_ARGUMENT;
    const double dr = mode[0], di = mode[1];                                 /* decay */
    const double v0r = mode[2], v0i = mode[3], v1r = mode[4], v1i = mode[5]; /* varying part's weights */
    const double cr = mode[6], ci = mode[7]; /* constant part's weight (on the previous sample) */
    const double a0 = accel_ms2[0];
    double zvr = 0.0, zvi = 0.0, zcr = 0.0, zci = 0.0; /* filter states */
    double peak = -INFINITY;
    for (int32_t k = 0; k < n; ++k) {
        double u = accel_ms2[k] - a0;
        double yvr = v0r * u + zvr, yvi = v0i * u + zvi; /* varying: y = b0 u + z */
        double ycr = zcr, yci = zci;                     /* constant: b0 = 0 */
        zvr = v1r * u + (dr * yvr - di * yvi);           /* z = b1 u + decay y */
        zvi = v1i * u + (dr * yvi + di * yvr);
        zcr = cr + (dr * ycr - di * yci);
        zci = ci + (dr * yci + di * ycr);
        double delta = 2.0 * (yvr + (a0 * ycr));
        peak = delta > peak ? delta : peak;
    }
    *peak_m = peak;
    return MRS_OK;
}
