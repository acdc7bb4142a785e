/* SignalSource: a generic FMI 2.0 Co-Simulation FMU whose Real outputs replay a table of samples.

   resources/signals.txt holds "ROWS COLUMNS" and then ROWS lines "t y_0 ... y_{COLUMNS-1}" with increasing t.
   Output j (value reference j) is y_j at the current time, linear between samples and held beyond the ends; a
   time within SNAP (a fraction of the sample interval) of a sample gives that sample exactly.
   The modelDescription (written by cosim.apps.ssp_export) declares the outputs; the binary is the same for every table. */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define SNAP 1e-9

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2String name;
    size_t rows, cols;
    double *t, *y;          /* t[rows], y[rows * cols] */
    double time;
    size_t cursor;          /* row with t[cursor] <= time, kept between calls */
} Source;

static void say(Source *s, fmi2Status status, const char *message) {
    if (s->cb.logger) s->cb.logger(s->cb.componentEnvironment, s->name, status, "logStatusError", message);
}

static int hex(int c) { return isdigit(c) ? c - '0' : tolower(c) - 'a' + 10; }

/* file:///a/b%20c -> /a/b c (the resource URI as a local path) */
static void uri_to_path(const char *uri, char *path, size_t size) {
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) p += 7;
    else if (strncmp(p, "file:", 5) == 0) p += 5;
    if (strncmp(p, "localhost/", 10) == 0) p += 9;
    size_t n = 0;
    for (; *p && n + 1 < size; p++) {
        if (*p == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            path[n++] = (char)(hex(p[1]) * 16 + hex(p[2]));
            p += 2;
        } else {
            path[n++] = *p;
        }
    }
    path[n] = '\0';
}

static int load(Source *s, const char *resources) {
    char path[4096];
    uri_to_path(resources, path, sizeof path - 16);
    size_t len = strlen(path);
    if (len && path[len - 1] != '/') strcat(path, "/");
    strcat(path, "signals.txt");
    FILE *f = fopen(path, "r");
    if (!f) { say(s, fmi2Error, "cannot open resources/signals.txt"); return 0; }
    int ok = fscanf(f, "%zu %zu", &s->rows, &s->cols) == 2 && s->rows > 0;
    if (ok) {
        s->t = calloc(s->rows, sizeof(double));
        s->y = calloc(s->rows * (s->cols ? s->cols : 1), sizeof(double));
        ok = s->t && s->y;
    }
    for (size_t i = 0; ok && i < s->rows; i++) {
        ok = fscanf(f, "%lf", &s->t[i]) == 1 && (i == 0 || s->t[i] > s->t[i - 1]);
        for (size_t j = 0; ok && j < s->cols; j++) ok = fscanf(f, "%lf", &s->y[i * s->cols + j]) == 1;
    }
    fclose(f);
    if (!ok) say(s, fmi2Error, "resources/signals.txt: expected ROWS COLUMNS, then rows of t y... with increasing t");
    return ok;
}

static double value(Source *s, size_t j) {
    size_t n = s->rows, i = s->cursor;
    double t = s->time;
    if (t <= s->t[0] || n == 1) return s->y[j];
    if (t >= s->t[n - 1]) return s->y[(n - 1) * s->cols + j];
    while (i > 0 && s->t[i] > t) i--;
    while (i + 1 < n && s->t[i + 1] <= t) i++;
    s->cursor = i;
    if (i + 1 >= n) return s->y[i * s->cols + j];
    double w = (t - s->t[i]) / (s->t[i + 1] - s->t[i]);
    double a = s->y[i * s->cols + j], b = s->y[(i + 1) * s->cols + j];
    /* a time within SNAP of a sample is that sample: the master's communication points are the table's times,
       computed as t + h, which may be an ulp off */
    if (w < SNAP) return a;
    if (w > 1.0 - SNAP) return b;
    return a + w * (b - a);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)guid; (void)visible; (void)logging;
    Source *s = calloc(1, sizeof(Source));
    if (!s || !cb) { free(s); return NULL; }
    s->cb = *cb;
    s->name = name;
    if (type != fmi2CoSimulation) { say(s, fmi2Error, "only Co-Simulation is supported"); free(s); return NULL; }
    if (!resources || !load(s, resources)) { free(s->t); free(s->y); free(s); return NULL; }
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Source *s = c;
    if (s) { free(s->t); free(s->y); free(s); }
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    ((Source *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { ((Source *)c)->cursor = 0; return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Source *s = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= s->cols) { say(s, fmi2Error, "fmi2GetReal: unknown value reference"); return fmi2Error; }
        v[k] = value(s, vr[k]);
    }
    return fmi2OK;
}

static fmi2Status refuse(fmi2Component c, const char *what) {
    say(c, fmi2Error, what);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetInteger: no Integer variables") : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetBoolean: no Boolean variables") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetString: no String variables") : fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetReal: the outputs cannot be set") : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetInteger: no Integer variables") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetBoolean: no Boolean variables") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetString: no String variables") : fmi2OK;
}

/* The FMU state is the time and the table cursor (a master that rolls steps back saves and restores it). */
typedef struct { double time; size_t cursor; } State;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) {
    Source *s = c;
    if (!st) return refuse(c, "fmi2GetFMUstate: no state pointer");
    State *state = *st ? (State *)*st : malloc(sizeof(State));
    if (!state) return refuse(c, "fmi2GetFMUstate: out of memory");
    state->time = s->time;
    state->cursor = s->cursor;
    *st = state;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {
    Source *s = c;
    if (!st) return refuse(c, "fmi2SetFMUstate: no state");
    s->time = ((State *)st)->time;
    s->cursor = ((State *)st)->cursor;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) {
    (void)c;
    if (st) { free(*st); *st = NULL; }
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {
    (void)st; (void)n; return refuse(c, "no serialized FMU state");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)st; (void)b; (void)n; return refuse(c, "no serialized FMU state");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st) {
    (void)b; (void)n; (void)st; return refuse(c, "no serialized FMU state");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return refuse(c, "no directional derivatives");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)vr; (void)order; (void)v; return n ? refuse(c, "no inputs") : fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)vr; (void)order; (void)v; return n ? refuse(c, "no output derivatives") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void)no_prior;
    ((Source *)c)->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetStatus: no asynchronous steps");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetRealStatus: no asynchronous steps");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetIntegerStatus: no asynchronous steps");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetBooleanStatus: no asynchronous steps");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetStringStatus: no asynchronous steps");
}
