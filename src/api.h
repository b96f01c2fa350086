/*
 * Internal side of the public ms_sim handle (include/morphosurf.h, api.c):
 * access to the wrapped model for the tests and the program.  Not
 * installed; a program using the library sees only morphosurf.h.
 */
#ifndef MS_API_H
#define MS_API_H

#include "model.h"
#include "morphosurf.h"

/* The model inside sim, or NULL if sim is NULL or not built. */
const ms_model *ms_sim_model(const ms_sim *sim);

/* The parameters of sim (those the model was built with once it is
 * built), or NULL if sim is NULL. */
const ms_config *ms_sim_config(const ms_sim *sim);

#endif
