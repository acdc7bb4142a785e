/* The full FMU state of the shared glue: an FMU state is an owned blob holding exactly its serialized bytes
 * (format in eps_state.c), so get/set and serialize/deserialize share one format and one validation, and a
 * foreign, freed or garbage FMU state pointer is refused without being dereferenced. Every EPS_ERROR return
 * has logged a message naming the function and the problem (eps_fail).
 */
#ifndef EPS_STATE_H
#define EPS_STATE_H

#include <stddef.h>

#include "eps_instance.h"

EpsStatus eps_get_fmu_state(EpsInstance *c, const char *fn, void **state);
EpsStatus eps_set_fmu_state(EpsInstance *c, const char *fn, void *state);
EpsStatus eps_free_fmu_state(EpsInstance *c, const char *fn, void **state);
EpsStatus eps_serialized_size(EpsInstance *c, const char *fn, void *state, size_t *size);
EpsStatus eps_serialize(EpsInstance *c, const char *fn, void *state, unsigned char *buf, size_t size);
EpsStatus eps_deserialize(EpsInstance *c, const char *fn, const unsigned char *buf, size_t size, void **state);

void eps_free_fmu_states(EpsInstance *c);  /* every FMU state of c, when c is freed */

#endif
