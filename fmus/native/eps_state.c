/* The FMU state of the shared glue: get/set/free, serialization and its validation (see eps_state.h). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eps_instance.h"
#include "eps_state.h"

#define BLOB_COOKIE 0x4550535354ULL  /* "EPSST": a live FMU state */

struct EpsBlob {
    uint64_t cookie;
    EpsBlob *next;
    size_t size;
    unsigned char data[];
};

void eps_free_fmu_states(EpsInstance *c)
{
    EpsBlob *b = c->blobs;
    while (b) {
        EpsBlob *next = b->next;
        b->cookie = 0;
        free(b);
        b = next;
    }
    c->blobs = NULL;
}

/* ---- FMU state -------------------------------------------------------------------------------------
 * An FMU state is an owned blob that holds exactly the serialized bytes, so get/set and
 * serialize/deserialize share one format and one validation:
 *   "EPSSTATE" | u32 format | u32 total size | char token[48] | u32 n_vars | u32 n_x |
 *   i32 machine state | i32 interface | i32 ready | i32 0 | f64 time | f64 v[n_vars] | f64 x[n_x] |
 *   u64 FNV-1a checksum of everything before it.
 * Blobs are handed out only by this instance and looked up in its own list before use, so a foreign,
 * freed or garbage FMU state pointer is refused without being dereferenced. */

#define FORMAT 1
#define TOKEN_LEN 48
#define HEADER (8 + 4 + 4 + TOKEN_LEN + 6 * 4 + 8)

static size_t state_size(const EpsModel *m)
{
    return HEADER + 8 * (size_t)(m->n_vars + m->n_x) + 8;
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ULL;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static void put(unsigned char **p, const void *src, size_t n)
{
    memcpy(*p, src, n);
    *p += n;
}

static void take(const unsigned char **p, void *dst, size_t n)
{
    memcpy(dst, *p, n);
    *p += n;
}

static void write_state(const EpsInstance *c, unsigned char *buf)
{
    const EpsModel *m = c->m;
    unsigned char *p = buf;
    char token[TOKEN_LEN] = {0};
    const uint32_t format = FORMAT, size = (uint32_t)state_size(m), nv = m->n_vars, ns = m->n_x;
    const int32_t fields[4] = {c->state, (int32_t)c->iface, c->ready, 0};
    strncpy(token, m->token, TOKEN_LEN - 1);
    put(&p, "EPSSTATE", 8);
    put(&p, &format, 4);
    put(&p, &size, 4);
    put(&p, token, TOKEN_LEN);
    put(&p, &nv, 4);
    put(&p, &ns, 4);
    put(&p, fields, sizeof fields);
    put(&p, &c->time, 8);
    put(&p, c->v, 8 * (size_t)m->n_vars);
    put(&p, c->x, 8 * (size_t)m->n_x);
    const uint64_t sum = fnv1a(buf, (size_t)(p - buf));
    put(&p, &sum, 8);
}

typedef struct {
    int32_t state, iface, ready;
    double time;
    const unsigned char *v, *x;  /* into the buffer (possibly unaligned) */
} ParsedState;

/* Check every byte of a serialized state before anything of it is used; 0 and a message if bad. */
static int parse_state(const EpsInstance *c, const unsigned char *buf, size_t size, ParsedState *out, char *msg,
                       size_t len)
{
    const EpsModel *m = c->m;
    const size_t expected = state_size(m);
    const unsigned char *p = buf;
    uint32_t format, total, nv, ns;
    int32_t fields[4];
    char token[TOKEN_LEN];
    uint64_t sum;

    if (size < 8 + 8 || memcmp(buf, "EPSSTATE", 8) != 0) {
        snprintf(msg, len, "not a serialized FMU state of this FMU (%zu bytes, no EPSSTATE header)", size);
        return 0;
    }
    p += 8;
    take(&p, &format, 4);
    take(&p, &total, 4);
    if (format != FORMAT) {
        snprintf(msg, len, "serialized state format %u, this binary reads format %d", format, FORMAT);
        return 0;
    }
    if (size != expected || total != expected) {
        snprintf(msg, len, "serialized state has %zu bytes (header says %u); %s needs exactly %zu: truncated or "
                 "padded", size, total, m->identifier, expected);
        return 0;
    }
    memcpy(&sum, buf + size - 8, 8);
    if (sum != fnv1a(buf, size - 8)) {
        snprintf(msg, len, "serialized state checksum mismatch: the bytes are corrupted");
        return 0;
    }
    take(&p, token, TOKEN_LEN);
    token[TOKEN_LEN - 1] = 0;
    if (strcmp(token, m->token) != 0) {
        snprintf(msg, len, "serialized state belongs to another FMU (token %s, this is %s %s)", token,
                 m->identifier, m->token);
        return 0;
    }
    take(&p, &nv, 4);
    take(&p, &ns, 4);
    take(&p, fields, sizeof fields);
    take(&p, &out->time, 8);
    out->state = fields[0];
    out->iface = fields[1];
    out->ready = fields[2];
    out->v = p;
    out->x = p + 8 * (size_t)m->n_vars;
    if (nv != m->n_vars || ns != m->n_x) {
        snprintf(msg, len, "serialized state has %u variables and %u states, expected %u and %u", nv, ns, m->n_vars,
                 m->n_x);
        return 0;
    }
    if (out->iface != (int32_t)c->iface) {
        snprintf(msg, len, "serialized state is of a %s instance, this one is %s",
                 out->iface == EPS_ME ? "Model Exchange" : "Co-Simulation",
                 c->iface == EPS_ME ? "Model Exchange" : "Co-Simulation");
        return 0;
    }
    const int allowed = c->iface == EPS_ME ? (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
                                           : (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_TERMINATED | ST_ERROR);
    if (!(out->state & allowed) || (out->state & (out->state - 1)) || (out->ready != 0 && out->ready != 1)) {
        snprintf(msg, len, "serialized state has an invalid machine state %d / ready flag %d", out->state, out->ready);
        return 0;
    }
    if (!isfinite(out->time)) {
        snprintf(msg, len, "serialized state has time = %g", out->time);
        return 0;
    }
    double *v = malloc(8 * (size_t)m->n_vars);
    if (!v) {
        snprintf(msg, len, "out of memory");
        return 0;
    }
    memcpy(v, out->v, 8 * (size_t)m->n_vars);
    int ok = 1;
    for (unsigned i = 0; ok && i < m->n_vars; i++) {
        if (m->vars[i].causality == EPS_OUTPUT || m->vars[i].causality == EPS_LOCAL) continue;
        if (!isfinite(v[i]) || (m->vars[i].type == EPS_ENUM && !eps_enum_ok(&m->vars[i], v[i]))) {
            snprintf(msg, len, "serialized state has an invalid value %g for %s", v[i], m->vars[i].name);
            ok = 0;
        }
    }
    for (unsigned i = 0; ok && i < m->n_x; i++) {
        double xi;
        memcpy(&xi, out->x + 8 * (size_t)i, 8);
        if (!isfinite(xi)) {
            snprintf(msg, len, "serialized state has a non-finite continuous state %u", i);
            ok = 0;
        }
    }
    if (ok && out->ready) {
        char why[400];
        if (eps_check_parameters(v, why, sizeof why)) {
            snprintf(msg, len, "serialized state has invalid parameters: %s", why);
            ok = 0;
        }
    }
    free(v);
    return ok;
}

/* Whether the parameters in the serialized values v (8 bytes each, possibly unaligned) differ from the
   instance's: then the model's derived data must be set up again. */
static int parameters_differ(const EpsInstance *c, const unsigned char *v)
{
    for (unsigned i = 0; i < c->m->n_vars; i++)
        if (c->m->vars[i].causality == EPS_PARAMETER && memcmp(&c->v[i], v + 8 * (size_t)i, 8) != 0) return 1;
    return 0;
}

static void apply_state(EpsInstance *c, const ParsedState *s)
{
    /* The same parameters keep the model's derived data (discretizations cached per step size): a master that
       restores a state at every iteration of a step would otherwise recompute them at every doStep. */
    const int again = !c->ready || !s->ready || parameters_differ(c, s->v);
    memcpy(c->v, s->v, 8 * (size_t)c->m->n_vars);
    memcpy(c->x, s->x, 8 * (size_t)c->m->n_x);
    c->time = s->time;
    c->state = s->state;
    c->ready = s->ready;
    if (c->ready && again) c->m->setup(c->v, c->work);
    eps_clear_input_derivatives(c);  /* they belong to the next step of the state they were set in */
    c->dirty = 1;
}

static EpsBlob *owned(const EpsInstance *c, const void *p)
{
    for (EpsBlob *b = c->blobs; b; b = b->next)
        if ((const void *)b == p) return b->cookie == BLOB_COOKIE ? b : NULL;
    return NULL;
}

static EpsBlob *new_blob(EpsInstance *c)
{
    const size_t size = state_size(c->m);
    EpsBlob *b = calloc(1, sizeof(EpsBlob) + size);
    if (!b) return NULL;
    b->cookie = BLOB_COOKIE;
    b->size = size;
    b->next = c->blobs;
    c->blobs = b;
    return b;
}

/* The blob a get or deserialize writes into: *state's own when it is one of this instance's, a new one for NULL. */
static EpsStatus target(EpsInstance *c, const char *fn, void *state, EpsBlob **b)
{
    if (state) {
        *b = owned(c, state);
        if (!*b) return eps_fail(c, "%s: *FMUstate = %p is not an FMU state of this instance (to get a new one, "
                                 "pass a pointer to NULL)", fn, state);
    } else {
        *b = new_blob(c);
        if (!*b) return eps_fail(c, "%s: out of memory", fn);
    }
    return EPS_OK;
}

EpsStatus eps_get_fmu_state(EpsInstance *c, const char *fn, void **state)
{
    EpsBlob *b;
    if (!state) return eps_fail(c, "%s: FMUstate is NULL", fn);
    if (target(c, fn, *state, &b) != EPS_OK) return EPS_ERROR;
    write_state(c, b->data);
    *state = b;
    return EPS_OK;
}

EpsStatus eps_set_fmu_state(EpsInstance *c, const char *fn, void *state)
{
    char msg[512];
    ParsedState s;
    EpsBlob *b = owned(c, state);
    if (!state) return eps_fail(c, "%s: FMUstate is NULL", fn);
    if (!b) return eps_fail(c, "%s: FMUstate %p is not an FMU state of this instance (foreign, freed or garbage)",
                            fn, state);
    if (!parse_state(c, b->data, b->size, &s, msg, sizeof msg)) return eps_fail(c, "%s: %s", fn, msg);
    apply_state(c, &s);
    return EPS_OK;
}

EpsStatus eps_free_fmu_state(EpsInstance *c, const char *fn, void **state)
{
    if (!state) return eps_fail(c, "%s: FMUstate is NULL", fn);
    if (!*state) return EPS_OK;
    if (!owned(c, *state))
        return eps_fail(c, "%s: FMUstate %p is not an FMU state of this instance (foreign, freed or garbage)", fn,
                        *state);
    for (EpsBlob **link = &c->blobs; *link; link = &(*link)->next) {
        if ((void *)*link == *state) {
            EpsBlob *b = *link;
            *link = b->next;
            b->cookie = 0;
            free(b);
            break;
        }
    }
    *state = NULL;
    return EPS_OK;
}

EpsStatus eps_serialized_size(EpsInstance *c, const char *fn, void *state, size_t *size)
{
    EpsBlob *b = owned(c, state);
    if (!b) return eps_fail(c, "%s: FMUstate %p is not an FMU state of this instance", fn, state);
    if (!size) return eps_fail(c, "%s: size is NULL", fn);
    *size = b->size;
    return EPS_OK;
}

EpsStatus eps_serialize(EpsInstance *c, const char *fn, void *state, unsigned char *buf, size_t size)
{
    EpsBlob *b = owned(c, state);
    if (!b) return eps_fail(c, "%s: FMUstate %p is not an FMU state of this instance", fn, state);
    if (!buf) return eps_fail(c, "%s: serializedState is NULL", fn);
    if (size < b->size) return eps_fail(c, "%s: buffer of %zu bytes, the state needs %zu", fn, size, b->size);
    memcpy(buf, b->data, b->size);
    return EPS_OK;
}

EpsStatus eps_deserialize(EpsInstance *c, const char *fn, const unsigned char *buf, size_t size, void **state)
{
    char msg[512];
    ParsedState s;
    EpsBlob *b;
    if (!buf) return eps_fail(c, "%s: serializedState is NULL", fn);
    if (!state) return eps_fail(c, "%s: FMUstate is NULL", fn);
    if (!parse_state(c, buf, size, &s, msg, sizeof msg)) return eps_fail(c, "%s: %s", fn, msg);
    if (target(c, fn, *state, &b) != EPS_OK) return EPS_ERROR;
    memcpy(b->data, buf, size);
    *state = b;
    return EPS_OK;
}
