/* A hand-written FMI 2.0 Co-Simulation FMU of an electro-hydraulic actuator: a plant that
 * ehatune did not write, to try `[plant] fmu = ...` on. Its model is deliberately not
 * ehatune's: a first-order motor, a compressible oil column, a load with Karnopp
 * stick-slip friction (stuck while |v| < 1 µm/s and the driving force is below static
 * friction; sliding, a Stribeck drop from static to Coulomb friction), integrated by
 * semi-implicit Euler at 20 substeps per communication step.
 *
 * Its variable names are its own (ehatune connects them with `plant.fmu_ports`):
 *   inputs  motor_voltage (V), load_force (N)
 *   outputs position (m), velocity (m/s), pressure_difference (Pa)
 *   parameter position_start (m)
 *
 * Build: cc -std=gnu99 -O2 -fPIC -shared -o hand_eha.so hand_eha.c -lm, then pack
 * modelDescription.xml and binaries/linux64/hand_eha.so into a ZIP named *.fmu. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef int fmi2Status;
typedef int fmi2Boolean;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
#define fmi2OK 0
#define fmi2Error 3
#define EXPORT __attribute__((visibility("default")))

#define GUID "{hand-written-eha-1}"

enum { VR_U = 0, VR_F = 1, VR_X = 2, VR_V = 3, VR_DP = 4, VR_X0 = 5 };

/* the plant: a 30 kg load, softer oil than the paper's, Karnopp friction */
static const double MASS = 30.0, AREA = 5.05e-4, DISPLACEMENT = 1.6925e-7, VOLUME = 6.1e-5,
                    BULK = 1.5e8, LEAK = 1.5e-13, MOTOR_GAIN = 40.55, MOTOR_TAU = 0.0102,
                    VISCOUS = 1500.0, COULOMB = 12.0, STATIC = 20.0, V_STRIBECK = 2e-3,
                    V_STICK = 1e-6;

typedef struct {
    double u, f, x0;
    double w, dp, v, x, t;
} Plant;

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const char *const *cat) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

static void rest(Plant *p) {
    p->w = 0.0; p->dp = 0.0; p->v = 0.0; p->x = p->x0; p->t = 0.0; p->u = 0.0; p->f = 0.0;
}

EXPORT fmi2Component fmi2Instantiate(const char *name, int type, const char *guid, const char *res,
                                     const void *callbacks, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)res; (void)callbacks; (void)visible; (void)logging;
    if (type != 1 || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Plant *p = calloc(1, sizeof(Plant));
    if (p) rest(p);
    return p;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stop_on, fmi2Real stop) {
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    ((Plant *)c)->t = start;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Plant *p = c;
    p->x0 = 0.0;
    rest(p);
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference *vr, size_t n, fmi2Real *out) {
    Plant *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_U: out[i] = p->u; break;
        case VR_F: out[i] = p->f; break;
        case VR_X: out[i] = p->x; break;
        case VR_V: out[i] = p->v; break;
        case VR_DP: out[i] = p->dp; break;
        case VR_X0: out[i] = p->x0; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference *vr, size_t n, const fmi2Real *v) {
    Plant *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_U: p->u = v[i]; break;
        case VR_F: p->f = v[i]; break;
        case VR_X0: p->x0 = v[i]; p->x = v[i]; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    (void)no_set_prior;
    Plant *p = c;
    const int n = 20;
    const double dt = h / n;
    for (int k = 0; k < n; k++) {
        p->w += dt * (MOTOR_GAIN * p->u - p->w) / MOTOR_TAU;
        double q = DISPLACEMENT * p->w - AREA * p->v - LEAK * p->dp;
        p->dp += dt * (2.0 * BULK / VOLUME) * q;
        double drive = AREA * p->dp - p->f;
        double a;
        if (fabs(p->v) < V_STICK && fabs(drive) <= STATIC) {
            p->v = 0.0;
            a = 0.0;
        } else {
            double sign = fabs(p->v) < V_STICK ? (drive > 0 ? 1.0 : -1.0) : (p->v > 0 ? 1.0 : -1.0);
            double r = p->v / V_STRIBECK;
            double slip = COULOMB + (STATIC - COULOMB) * exp(-r * r);
            a = (drive - VISCOUS * p->v - slip * sign) / MASS;
        }
        p->v += dt * a;
        p->x += dt * p->v;
    }
    p->t = t + h;
    return isfinite(p->x) && isfinite(p->dp) ? fmi2OK : fmi2Error;
}
