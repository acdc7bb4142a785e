/* A plain C importer for the native EPS FMUs: no Python in this process.
 *
 *   fmu_host smoke  SO FMI TOKEN [vr=value ...] steps=N h=H get=VR [me]
 *   fmu_host memory SO FMI TOKEN cycles=N input=VR
 *   fmu_host abuse  SO FMI TOKEN NAME input=VR output=VR fixed=VR positive=VR [enum=VR items=N] [period=T]
 *
 * dlopens the FMU binary (FMI 2.0 or 3.0), drives it through one FMI interface table, and prints results
 * on stdout. `abuse NAME` runs one call-sequence abuse: it exits 0 and prints "PASS ..." only if every
 * abusive call returned an error status with a log message naming the problem (and the instance was
 * usable again after reset where FMI allows it); a crash is a signal, which the test reports as failure.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

/* ---- log capture ----------------------------------------------------------------------------- */

static char last_msg[2048];
static int n_msgs;

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat,
                    fmi2String fmt, ...)
{
    va_list ap;
    (void)env; (void)name; (void)status; (void)cat;
    va_start(ap, fmt);
    vsnprintf(last_msg, sizeof last_msg, fmt, ap);
    va_end(ap);
    n_msgs++;
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String cat, fmi3String msg)
{
    (void)env; (void)status; (void)cat;
    snprintf(last_msg, sizeof last_msg, "%s", msg);
    n_msgs++;
}

/* ---- one interface over FMI 2 and FMI 3 ------------------------------------------------------------ */

enum { OK = 0, ERR = 3 };
static void *lib;
static int fmi;
static const char *token;

#define SYM(name) ((void *)dlsym(lib, name))
#define F2(name) ((name##TYPE *)SYM(#name))
#define F3(name) ((name##TYPE *)SYM(#name))

static void *inst(int me, const char *name, const char *tok)
{
    if (fmi == 2) {
        static fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
        return F2(fmi2Instantiate)(name, me ? fmi2ModelExchange : fmi2CoSimulation, tok, NULL, &cb, fmi2False,
                                   fmi2False);
    }
    if (me) return F3(fmi3InstantiateModelExchange)(name, tok, NULL, false, false, NULL, logger3);
    return F3(fmi3InstantiateCoSimulation)(name, tok, NULL, false, false, false, false, NULL, 0, NULL, logger3, NULL);
}
static void free_inst(void *c)
{
    if (fmi == 2) F2(fmi2FreeInstance)(c);
    else F3(fmi3FreeInstance)(c);
}
static int enter_init(void *c)
{
    if (fmi == 2) {
        int s = F2(fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        return s ? s : (int)F2(fmi2EnterInitializationMode)(c);
    }
    return F3(fmi3EnterInitializationMode)(c, false, 0.0, 0.0, false, 0.0);
}
static int exit_init(void *c)
{
    return fmi == 2 ? (int)F2(fmi2ExitInitializationMode)(c) : (int)F3(fmi3ExitInitializationMode)(c);
}
static int do_step(void *c, double t, double h)
{
    if (fmi == 2) return F2(fmi2DoStep)(c, t, h, fmi2True);
    bool ev, term, early;
    double last;
    return F3(fmi3DoStep)(c, t, h, true, &ev, &term, &early, &last);
}
static int get_real(void *c, const unsigned *vr, size_t n, double *v)
{
    return fmi == 2 ? (int)F2(fmi2GetReal)(c, vr, n, v) : (int)F3(fmi3GetFloat64)(c, vr, n, v, n);
}
static int set_real(void *c, const unsigned *vr, size_t n, const double *v)
{
    return fmi == 2 ? (int)F2(fmi2SetReal)(c, vr, n, v) : (int)F3(fmi3SetFloat64)(c, vr, n, v, n);
}
static int set_int(void *c, unsigned vr, long long value)
{
    if (fmi == 2) {
        int v = (int)value;
        return F2(fmi2SetInteger)(c, &vr, 1, &v);
    }
    int64_t v = value;
    return F3(fmi3SetInt64)(c, &vr, 1, &v, 1);
}
static int terminate(void *c) { return fmi == 2 ? (int)F2(fmi2Terminate)(c) : (int)F3(fmi3Terminate)(c); }
static int reset(void *c) { return fmi == 2 ? (int)F2(fmi2Reset)(c) : (int)F3(fmi3Reset)(c); }
static int get_state(void *c, void **s)
{
    return fmi == 2 ? (int)F2(fmi2GetFMUstate)(c, s) : (int)F3(fmi3GetFMUState)(c, s);
}
static int set_state(void *c, void *s)
{
    return fmi == 2 ? (int)F2(fmi2SetFMUstate)(c, s) : (int)F3(fmi3SetFMUState)(c, s);
}
static int free_state(void *c, void **s)
{
    return fmi == 2 ? (int)F2(fmi2FreeFMUstate)(c, s) : (int)F3(fmi3FreeFMUState)(c, s);
}
static int ser_size(void *c, void *s, size_t *n)
{
    return fmi == 2 ? (int)F2(fmi2SerializedFMUstateSize)(c, s, n) : (int)F3(fmi3SerializedFMUStateSize)(c, s, n);
}
static int serialize(void *c, void *s, unsigned char *buf, size_t n)
{
    return fmi == 2 ? (int)F2(fmi2SerializeFMUstate)(c, s, (fmi2Byte *)buf, n)
                    : (int)F3(fmi3SerializeFMUState)(c, s, buf, n);
}
static int deserialize(void *c, const unsigned char *buf, size_t n, void **s)
{
    return fmi == 2 ? (int)F2(fmi2DeSerializeFMUstate)(c, (const fmi2Byte *)buf, n, s)
                    : (int)F3(fmi3DeserializeFMUState)(c, buf, n, s);
}
static int enter_ct(void *c)
{
    if (fmi == 2) {
        fmi2EventInfo info;
        int s = F2(fmi2NewDiscreteStates)(c, &info);
        return s ? s : (int)F2(fmi2EnterContinuousTimeMode)(c);
    }
    bool a, b, d, e, f;
    double t;
    int s = F3(fmi3UpdateDiscreteStates)(c, &a, &b, &d, &e, &f, &t);
    return s ? s : (int)F3(fmi3EnterContinuousTimeMode)(c);
}
static int set_states(void *c, const double *x, size_t n)
{
    return fmi == 2 ? (int)F2(fmi2SetContinuousStates)(c, x, n) : (int)F3(fmi3SetContinuousStates)(c, x, n);
}
static int get_derivs(void *c, double *dx, size_t n)
{
    return fmi == 2 ? (int)F2(fmi2GetDerivatives)(c, dx, n) : (int)F3(fmi3GetContinuousStateDerivatives)(c, dx, n);
}

/* ---- arguments ---------------------------------------------------------------------------------------- */

static int argc_;
static char **argv_;

static double arg(const char *key, double fallback)
{
    size_t n = strlen(key);
    for (int i = 5; i < argc_; i++)
        if (strncmp(argv_[i], key, n) == 0 && argv_[i][n] == '=') return atof(argv_[i] + n + 1);
    return fallback;
}

static long rss_kib(void)
{
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f) return -1;
    if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = -1;
    fclose(f);
    return resident * 4;  /* 4 KiB pages */
}

/* ---- abuse scenarios ------------------------------------------------------------------------------- */

static unsigned V_IN, V_OUT, V_FIXED, V_POS, V_ENUM;
static int ITEMS;
static double PERIOD;

static int failures;
#define CHECK(cond, ...) do { if (!(cond)) { printf("FAIL: " __VA_ARGS__); printf(" [last log: %s]\n", last_msg); \
                              failures++; } } while (0)

/* The call must return Error and log a message containing `needle`. */
static void expect_error(int status, const char *needle, const char *what)
{
    CHECK(status == ERR || status == 4, "%s returned %d, expected an error", what, status);
    CHECK(strstr(last_msg, needle) != NULL, "%s: log message lacks \"%s\"", what, needle);
    last_msg[0] = 0;
}

static void *ready_cs(void)
{
    void *c = inst(0, "abuse", token);
    if (!c || enter_init(c) != OK || exit_init(c) != OK) {
        printf("FAIL: clean instantiate/initialize failed [%s]\n", last_msg);
        exit(1);
    }
    return c;
}

/* After an error: fmi*Reset must bring the instance back; a full init + step must then succeed. */
static void expect_usable_after_reset(void *c)
{
    CHECK(reset(c) == OK, "reset after the error");
    CHECK(enter_init(c) == OK && exit_init(c) == OK, "initialization after reset");
    CHECK(do_step(c, 0.0, PERIOD) == OK, "doStep after reset");
    double y = NAN;
    CHECK(get_real(c, &V_OUT, 1, &y) == OK && isfinite(y), "output after reset");
}

static int abuse(const char *name)
{
    const double nan = NAN, one = 1.0, minus = -1.0;
    double y;
    unsigned bad = 999999;
    void *c = NULL, *s = NULL;

    if (!strcmp(name, "dostep_before_init")) {
        c = inst(0, "a", token);
        expect_error(do_step(c, 0.0, PERIOD), "not allowed in state Instantiated", "doStep before init");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "getter_before_init")) {
        c = inst(0, "a", token);
        expect_error(get_real(c, &V_OUT, 1, &y), "not allowed in state Instantiated", "getReal in Instantiated");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "exit_init_twice")) {
        c = ready_cs();
        expect_error(exit_init(c), "ExitInitializationMode: not allowed in state", "second exitInitializationMode");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "enter_init_twice")) {
        c = inst(0, "a", token);
        CHECK(enter_init(c) == OK, "first enterInitializationMode");
        expect_error(fmi == 2 ? (int)F2(fmi2EnterInitializationMode)(c)
                              : (int)F3(fmi3EnterInitializationMode)(c, false, 0, 0, false, 0),
                     "not allowed in state InitializationMode", "second enterInitializationMode");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "fixed_param_after_init")) {
        c = ready_cs();
        expect_error(set_real(c, &V_FIXED, 1, &one), "fixed parameter", "set fixed parameter after init");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "set_output")) {
        c = ready_cs();
        expect_error(set_real(c, &V_OUT, 1, &one), "is an output", "set an output");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "wrong_vr_get")) {
        c = ready_cs();
        expect_error(get_real(c, &bad, 1, &y), "no variable with value reference 999999", "getReal bad vr");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "wrong_vr_set")) {
        c = ready_cs();
        expect_error(set_real(c, &bad, 1, &one), "no variable with value reference 999999", "setReal bad vr");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "null_vr")) {
        c = ready_cs();
        expect_error(get_real(c, NULL, 1, &y), "vr is NULL", "getReal vr=NULL");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "null_value")) {
        c = ready_cs();
        expect_error(get_real(c, &V_OUT, 1, NULL), "value is NULL", "getReal value=NULL");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "null_component")) {
        CHECK(do_step(NULL, 0.0, PERIOD) == ERR, "doStep(NULL)");
        CHECK(get_real(NULL, &V_OUT, 1, &y) == ERR, "getReal(NULL)");
        CHECK(exit_init(NULL) == ERR, "exitInitializationMode(NULL)");
        free_inst(NULL);
    } else if (!strcmp(name, "double_free")) {
        c = ready_cs();
        void *other = ready_cs();  /* keeps the allocator from handing c's address out again */
        free_inst(c);
        free_inst(c);  /* must be a no-op */
        CHECK(do_step(c, 0.0, PERIOD) == ERR, "doStep on a freed instance");
        CHECK(do_step(other, 0.0, PERIOD) == OK, "the other instance still works");
        free_inst(other);
        c = NULL;
    } else if (!strcmp(name, "garbage_component")) {
        char junk[256];
        memset(junk, 0x5a, sizeof junk);
        CHECK(do_step(junk, 0.0, PERIOD) == ERR, "doStep on garbage");
        CHECK(get_real(junk, &V_OUT, 1, &y) == ERR, "getReal on garbage");
        free_inst(junk);
    } else if (!strcmp(name, "negative_step")) {
        c = ready_cs();
        expect_error(do_step(c, 0.0, -PERIOD), "must be > 0", "doStep with h < 0");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "zero_step")) {
        c = ready_cs();
        expect_error(do_step(c, 0.0, 0.0), "must be > 0", "doStep with h = 0");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "nan_step")) {
        c = ready_cs();
        expect_error(do_step(c, 0.0, nan), "must be > 0 and finite", "doStep with h = NaN");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "nan_input")) {
        c = ready_cs();
        expect_error(set_real(c, &V_IN, 1, &nan), "must be finite", "setReal NaN input");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "inf_input")) {
        c = ready_cs();
        const double inf = INFINITY;
        expect_error(set_real(c, &V_IN, 1, &inf), "must be finite", "setReal Inf input");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "invalid_parameter")) {
        c = inst(0, "a", token);
        CHECK(set_real(c, &V_POS, 1, &minus) == OK, "setting a parameter is checked at exitInitializationMode");
        CHECK(enter_init(c) == OK, "enterInitializationMode");
        expect_error(exit_init(c), "must be > 0 (rule: positive)", "exitInitializationMode with a bad parameter");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "enum_out_of_range")) {
        c = inst(0, "a", token);
        expect_error(set_int(c, V_ENUM, ITEMS + 1), "must be 1..", "enum above range");
        CHECK(reset(c) == OK, "reset");
        expect_error(set_int(c, V_ENUM, 0), "must be 1..", "enum 0");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "error_state_is_sticky")) {
        c = ready_cs();
        expect_error(do_step(c, 0.0, -1.0), "must be > 0", "bad step");
        expect_error(do_step(c, 0.0, PERIOD), "not allowed in state Error", "doStep in the Error state");
        CHECK(get_real(c, &V_OUT, 1, &y) == OK, "getters stay allowed in the Error state");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "step_after_terminate")) {
        c = ready_cs();
        CHECK(terminate(c) == OK, "terminate");
        expect_error(do_step(c, 0.0, PERIOD), "not allowed in state Terminated", "doStep after terminate");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "foreign_state")) {
        void *other = ready_cs();
        CHECK(get_state(other, &s) == OK, "get a state of another instance");
        c = ready_cs();
        expect_error(set_state(c, s), "not an FMU state of this instance", "setFMUstate with a foreign state");
        expect_usable_after_reset(c);
        CHECK(free_state(other, &s) == OK, "free it with its owner");
        free_inst(other);
    } else if (!strcmp(name, "garbage_state")) {
        char junk[512];
        memset(junk, 0x33, sizeof junk);
        c = ready_cs();
        expect_error(set_state(c, junk), "not an FMU state of this instance", "setFMUstate with garbage");
        CHECK(reset(c) == OK, "reset");
        void *p = junk;
        expect_error(free_state(c, &p), "not an FMU state of this instance", "freeFMUstate with garbage");
        CHECK(reset(c) == OK, "reset");
        expect_error(set_state(c, NULL), "FMUstate is NULL", "setFMUstate(NULL)");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "freed_state")) {
        c = ready_cs();
        CHECK(get_state(c, &s) == OK, "getFMUstate");
        void *copy = s;
        CHECK(free_state(c, &s) == OK && s == NULL, "freeFMUstate");
        expect_error(set_state(c, copy), "not an FMU state of this instance", "setFMUstate with a freed state");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "truncated_state") || !strcmp(name, "corrupted_state") ||
               !strcmp(name, "foreign_bytes")) {
        size_t n = 0;
        unsigned char *buf;
        c = ready_cs();
        CHECK(do_step(c, 0.0, PERIOD) == OK, "step");
        CHECK(get_state(c, &s) == OK && ser_size(c, s, &n) == OK && n > 64, "getFMUstate + size");
        buf = malloc(n);
        CHECK(serialize(c, s, buf, n) == OK, "serialize");
        void *s2 = NULL;
        if (!strcmp(name, "truncated_state")) {
            expect_error(deserialize(c, buf, n - 1, &s2), "truncated", "deserialize n-1 bytes");
            CHECK(reset(c) == OK, "reset");
            expect_error(deserialize(c, buf, 10, &s2), "not a serialized FMU state", "deserialize 10 bytes");
            CHECK(reset(c) == OK, "reset");
            expect_error(serialize(c, s, buf, n - 1), "the state needs", "serialize into a short buffer");
        } else if (!strcmp(name, "corrupted_state")) {
            buf[n / 2] ^= 0x40;
            expect_error(deserialize(c, buf, n, &s2), "checksum", "deserialize corrupted bytes");
        } else {
            /* another FMU's token with a valid checksum (FNV-1a 64 over all bytes before it) */
            uint64_t h = 1469598103934665603ULL;
            memcpy(buf + 16, "{not-this-fmu}", 15);
            for (size_t i = 0; i < n - 8; i++) h = (h ^ buf[i]) * 1099511628211ULL;
            memcpy(buf + n - 8, &h, 8);
            expect_error(deserialize(c, buf, n, &s2), "belongs to another FMU", "deserialize another FMU's bytes");
        }
        CHECK(s2 == NULL, "no state handed out on failure");
        free(buf);
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "state_roundtrip")) {
        /* not an abuse: get/serialize/deserialize/set restores the exact trajectory */
        size_t n = 0;
        double a[2], b[2];
        unsigned vr2[2] = {V_OUT, V_OUT};
        c = ready_cs();
        set_real(c, &V_IN, 1, &one);
        for (int k = 0; k < 10; k++) do_step(c, k * PERIOD, PERIOD);
        CHECK(get_state(c, &s) == OK && ser_size(c, s, &n) == OK, "get state");
        unsigned char *buf = malloc(n);
        CHECK(serialize(c, s, buf, n) == OK, "serialize");
        for (int k = 10; k < 20; k++) do_step(c, k * PERIOD, PERIOD);
        get_real(c, vr2, 2, a);
        void *other = ready_cs(), *s2 = NULL;
        CHECK(deserialize(other, buf, n, &s2) == OK && set_state(other, s2) == OK, "restore into another instance");
        for (int k = 10; k < 20; k++) do_step(other, k * PERIOD, PERIOD);
        get_real(other, vr2, 2, b);
        CHECK(a[0] == b[0] && isfinite(a[0]), "restored trajectory differs: %.17g vs %.17g", a[0], b[0]);
        free(buf);
        free_inst(other);
    } else if (!strcmp(name, "wrong_token")) {
        last_msg[0] = 0;
        c = inst(0, "a", "{00000000-0000-0000-0000-000000000000}");
        CHECK(c == NULL, "instantiate with a wrong token must fail");
        CHECK(strstr(last_msg, "does not match") != NULL, "no message about the token");
        c = inst(0, "", token);
        CHECK(c == NULL, "instantiate with an empty name must fail");
        c = inst(0, "a", NULL);
        CHECK(c == NULL, "instantiate with a NULL token must fail");
    } else if (!strcmp(name, "me_call_on_cs")) {
        double x[1] = {0};
        c = ready_cs();
        expect_error(set_states(c, x, 1), "a Model Exchange function", "setContinuousStates on a CS instance");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "cs_call_on_me")) {
        c = inst(1, "a", token);
        CHECK(enter_init(c) == OK && exit_init(c) == OK, "ME init");
        expect_error(do_step(c, 0.0, PERIOD), "a Co-Simulation function", "doStep on an ME instance");
        CHECK(reset(c) == OK, "reset");
    } else if (!strcmp(name, "wrong_nx")) {
        double dx[32];
        c = inst(1, "a", token);
        CHECK(enter_init(c) == OK && exit_init(c) == OK && enter_ct(c) == OK, "ME init");
        expect_error(get_derivs(c, dx, 31), "continuous states, called with 31", "getDerivatives nx=31");
        CHECK(reset(c) == OK, "reset");
    } else if (!strcmp(name, "nan_state")) {
        double x[32];
        size_t n = (size_t)arg("nx", 0);
        for (size_t i = 0; i < 32; i++) x[i] = 0.0;
        x[0] = NAN;
        c = inst(1, "a", token);
        CHECK(enter_init(c) == OK && exit_init(c) == OK && enter_ct(c) == OK, "ME init");
        expect_error(set_states(c, x, n), n ? "must be finite" : "called with", "setContinuousStates NaN");
        CHECK(reset(c) == OK, "reset");
    } else if (!strcmp(name, "step_ne_sample_time")) {
        c = ready_cs();
        expect_error(do_step(c, 0.0, 2 * PERIOD), "differs from sample_time", "doStep of 2 T");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "tunable_in_ct_mode")) {
        c = inst(1, "a", token);
        CHECK(enter_init(c) == OK && exit_init(c) == OK && enter_ct(c) == OK, "ME init");
        expect_error(set_int(c, V_ENUM, 1), "not allowed in state ContinuousTimeMode", "enum in CT mode");
        CHECK(reset(c) == OK, "reset");
    } else if (!strcmp(name, "nvalues_mismatch") && fmi == 3) {
        double v2[2];
        c = ready_cs();
        expect_error(F3(fmi3GetFloat64)(c, &V_OUT, 1, v2, 2), "nValues = 2", "getFloat64 nValues=2");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "no_such_type") && fmi == 3) {
        float f;
        c = ready_cs();
        expect_error(F3(fmi3GetFloat32)(c, &V_OUT, 1, &f, 1), "no Float32 variables", "getFloat32");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "no_such_type") && fmi == 2) {
        fmi2Boolean b;
        c = ready_cs();
        expect_error(F2(fmi2GetBoolean)(c, &V_OUT, 1, &b), "no Boolean variables", "getBoolean");
        expect_usable_after_reset(c);
    } else if (!strcmp(name, "unsupported_directional")) {
        double seed = 1, out;
        c = ready_cs();
        if (fmi == 2) expect_error(F2(fmi2GetDirectionalDerivative)(c, &V_OUT, 1, &V_IN, 1, &seed, &out),
                                   "not provided", "directional derivative");
        else expect_error(F3(fmi3GetDirectionalDerivative)(c, &V_OUT, 1, &V_IN, 1, &seed, 1, &out, 1),
                          "not provided", "directional derivative");
        expect_usable_after_reset(c);
    } else {
        printf("SKIP %s: not defined for FMI %d\n", name, fmi);
        return 0;
    }
    if (c) free_inst(c);
    if (failures) return 1;
    printf("PASS %s\n", name);
    return 0;
}

/* ---- main ---------------------------------------------------------------------------------------------- */

int main(int argc, char **argv)
{
    if (argc < 5) {
        fprintf(stderr, "usage: fmu_host smoke|memory|abuse SO FMI TOKEN ...\n");
        return 2;
    }
    argc_ = argc;
    argv_ = argv;
    fmi = atoi(argv[3]);
    token = argv[4];
    lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        printf("FAIL: dlopen: %s\n", dlerror());
        return 1;
    }
    PERIOD = arg("period", 1e-3);
    V_IN = (unsigned)arg("input", 0);
    V_OUT = (unsigned)arg("output", 0);
    V_FIXED = (unsigned)arg("fixed", 0);
    V_POS = (unsigned)arg("positive", 0);
    V_ENUM = (unsigned)arg("enum", 0);
    ITEMS = (int)arg("items", 1);

    if (!strcmp(argv[1], "smoke")) {
        const int me = arg("me", 0) != 0;
        void *c = inst(me, "smoke", token);
        if (!c) {
            printf("FAIL: instantiate [%s]\n", last_msg);
            return 1;
        }
        int st = enter_init(c);
        for (int i = 5; i < argc; i++) {  /* vr=value pairs set in initialization mode */
            unsigned vr;
            double v;
            if (sscanf(argv[i], "%u=%lf", &vr, &v) == 2) st |= set_real(c, &vr, 1, &v);
        }
        st |= exit_init(c);
        const int steps = (int)arg("steps", 100);
        if (me) {
            size_t nx = (size_t)arg("nx", 0);
            double dx[32];
            st |= enter_ct(c);
            st |= get_derivs(c, dx, nx);
            printf("status %d derivatives", st);
            for (size_t i = 0; i < nx; i++) printf(" %.17g", dx[i]);
            printf("\n");
        } else {
            for (int k = 0; k < steps; k++) st |= do_step(c, k * PERIOD, PERIOD);
            unsigned out = (unsigned)arg("get", 0);
            double y = NAN;
            st |= get_real(c, &out, 1, &y);
            printf("status %d value %.17g\n", st, y);
        }
        st |= terminate(c);
        free_inst(c);
        return st ? 1 : 0;
    }
    if (!strcmp(argv[1], "memory")) {
        const int cycles = (int)arg("cycles", 1000);
        const int leak = arg("leak", 0) != 0;  /* leak=1 skips FreeInstance: shows the check can see leaks */
        long at100 = 0;
        const double one = 1.0;
        for (int k = 1; k <= cycles; k++) {
            void *c = inst(0, "cycle", token), *s = NULL, *s2 = NULL;
            size_t n = 0;
            if (!c || enter_init(c) || set_real(c, &V_IN, 1, &one) || exit_init(c)) {
                printf("FAIL: cycle %d [%s]\n", k, last_msg);
                return 1;
            }
            for (int i = 0; i < 10; i++) do_step(c, i * PERIOD, PERIOD);
            unsigned char buf[4096];
            if (get_state(c, &s) || ser_size(c, s, &n) || n > sizeof buf || serialize(c, s, buf, n) ||
                deserialize(c, buf, n, &s2) || set_state(c, s2) || free_state(c, &s)) {
                printf("FAIL: state functions in cycle %d [%s]\n", k, last_msg);
                return 1;
            }
            /* s2 is left to fmi*FreeInstance, which must release it */
            terminate(c);
            if (!leak) free_inst(c);
            if (k == 100) at100 = rss_kib();
        }
        printf("rss_kib_after_100 %ld rss_kib_after_%d %ld\n", at100, cycles, rss_kib());
        return 0;
    }
    if (!strcmp(argv[1], "abuse")) {
        if (argc < 6) return 2;
        return abuse(argv[5]);
    }
    fprintf(stderr, "unknown command %s\n", argv[1]);
    return 2;
}
