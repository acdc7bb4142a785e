/* FMI 2.0 entry points (Co-Simulation and Model Exchange in one binary) over the shared glue.
 *
 * Each function first finds its instance in the registry (an unknown pointer gets fmi2Error), then checks
 * the call against the FMI 2.0 state machine (FMI 2.0.4, sections 3.2.3 and 4.2.4) and the interface the
 * instance was created for. Any fmi2Error has been logged and leaves the instance in the Error state, from
 * which fmi2Reset, fmi2SetFMUstate, fmi2FreeInstance and the getters are still allowed.
 */
#include <stddef.h>

#include "fmi2Functions.h"
#include "eps_instance.h"
#include "eps_state.h"

#define ALL_STATES ST_ANY
#define GETTERS (ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define SET_REAL (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT)
#define SET_DISCRETE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT)
#define ME_EVAL (ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)

#define ENTER(fn, states) \
    EpsInstance *c = eps_lookup(instance); \
    if (!c || !eps_enter(c, fn, states)) return fmi2Error
#define ENTER_IF(fn, iface, states) \
    EpsInstance *c = eps_lookup(instance); \
    if (!c || !eps_need_iface(c, fn, iface) || !eps_enter(c, fn, states)) return fmi2Error
#define ENTER_ME(fn, states) ENTER_IF(fn, EPS_ME, states)
#define ENTER_CS(fn, states) ENTER_IF(fn, EPS_CS, states)

/* The FMI 2 logger takes a printf format. The message goes in as the format with every '%' doubled, so a
 * printf-style logger prints it as is and a logger that ignores the format arguments (fmpy's) still sees
 * the whole text. */
static void emit(const EpsInstance *c, EpsStatus status, const char *category, const char *message)
{
    char escaped[2 * 1024 + 1];
    size_t n = 0;
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->logger;
    if (!logger) return;
    for (const char *p = message; *p && n + 2 < sizeof escaped; p++) {
        if (*p == '%') escaped[n++] = '%';
        escaped[n++] = *p;
    }
    escaped[n] = 0;
    logger((fmi2ComponentEnvironment)c->env, c->name, (fmi2Status)status, category, escaped);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component instance, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    ENTER("fmi2SetDebugLogging", ALL_STATES);
    return (fmi2Status)eps_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;  /* no callbacks: nowhere to report to */
    EpsAnyFn logger = (EpsAnyFn)functions->logger;
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return NULL;
    }
    return eps_instantiate(2, fmuType == fmi2ModelExchange ? EPS_ME : EPS_CS, instanceName, fmuGUID, emit, logger,
                           functions->componentEnvironment, loggingOn);
}

void fmi2FreeInstance(fmi2Component instance) { eps_free_instance(instance); }

fmi2Status fmi2SetupExperiment(fmi2Component instance, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    ENTER("fmi2SetupExperiment", ST_INSTANTIATED);
    return (fmi2Status)eps_setup_experiment(c, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component instance)
{
    ENTER("fmi2EnterInitializationMode", ST_INSTANTIATED);
    c->state = ST_INIT;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component instance)
{
    ENTER("fmi2ExitInitializationMode", ST_INIT);
    return (fmi2Status)eps_exit_init(c, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component instance)
{
    ENTER("fmi2Terminate", ST_STEP | ST_EVENT | ST_CONT);
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component instance)
{
    ENTER("fmi2Reset", ALL_STATES);
    eps_reset(c);
    return fmi2OK;
}

/* ---- variables ---------------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    ENTER("fmi2GetReal", GETTERS);
    return (fmi2Status)eps_get_real(c, "fmi2GetReal", vr, nvr, value, -1);
}

fmi2Status fmi2GetInteger(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    ENTER("fmi2GetInteger", GETTERS);
    return (fmi2Status)eps_get_enum(c, "fmi2GetInteger", vr, nvr, NULL, value);
}

fmi2Status fmi2GetBoolean(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)value;
    ENTER("fmi2GetBoolean", GETTERS);
    return (fmi2Status)eps_no_variables(c, "fmi2GetBoolean", "Boolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)value;
    ENTER("fmi2GetString", GETTERS);
    return (fmi2Status)eps_no_variables(c, "fmi2GetString", "String", vr, nvr);
}

fmi2Status fmi2SetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    ENTER("fmi2SetReal", SET_REAL);
    return (fmi2Status)eps_set_real(c, "fmi2SetReal", vr, nvr, value, -1);
}

fmi2Status fmi2SetInteger(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    ENTER("fmi2SetInteger", SET_DISCRETE);
    return (fmi2Status)eps_set_enum(c, "fmi2SetInteger", vr, nvr, NULL, value);
}

fmi2Status fmi2SetBoolean(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)value;
    ENTER("fmi2SetBoolean", SET_DISCRETE);
    return (fmi2Status)eps_no_variables(c, "fmi2SetBoolean", "Boolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)value;
    ENTER("fmi2SetString", SET_DISCRETE);
    return (fmi2Status)eps_no_variables(c, "fmi2SetString", "String", vr, nvr);
}

/* ---- FMU state ------------------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component instance, fmi2FMUstate *FMUstate)
{
    ENTER("fmi2GetFMUstate", ALL_STATES);
    return (fmi2Status)eps_get_fmu_state(c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component instance, fmi2FMUstate FMUstate)
{
    ENTER("fmi2SetFMUstate", ALL_STATES);
    return (fmi2Status)eps_set_fmu_state(c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component instance, fmi2FMUstate *FMUstate)
{
    ENTER("fmi2FreeFMUstate", ALL_STATES);
    return (fmi2Status)eps_free_fmu_state(c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component instance, fmi2FMUstate FMUstate, size_t *size)
{
    ENTER("fmi2SerializedFMUstateSize", ALL_STATES);
    return (fmi2Status)eps_serialized_size(c, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component instance, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    ENTER("fmi2SerializeFMUstate", ALL_STATES);
    return (fmi2Status)eps_serialize(c, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component instance, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    ENTER("fmi2DeSerializeFMUstate", ALL_STATES);
    return (fmi2Status)eps_deserialize(c, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                       FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component instance, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    ENTER("fmi2GetDirectionalDerivative", GETTERS);
    return (fmi2Status)eps_unsupported(c, "fmi2GetDirectionalDerivative",
                                       "not provided (providesDirectionalDerivative=false)");
}

/* ---- Model Exchange ------------------------------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component instance)
{
    ENTER_ME("fmi2EnterEventMode", ST_EVENT | ST_CONT);
    c->state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component instance, fmi2EventInfo *eventInfo)
{
    ENTER_ME("fmi2NewDiscreteStates", ST_EVENT);
    if (!eventInfo) return (fmi2Status)eps_fail(c, "fmi2NewDiscreteStates: eventInfo is NULL");
    eventInfo->newDiscreteStatesNeeded = fmi2False;  /* no discrete states, no events */
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component instance)
{
    ENTER_ME("fmi2EnterContinuousTimeMode", ST_EVENT);
    c->state = ST_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component instance, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_ME("fmi2CompletedIntegratorStep", ST_CONT);
    if (!enterEventMode || !terminateSimulation)
        return (fmi2Status)eps_fail(c, "fmi2CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component instance, fmi2Real time)
{
    ENTER_ME("fmi2SetTime", ST_EVENT | ST_CONT);
    return (fmi2Status)eps_set_time(c, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component instance, const fmi2Real x[], size_t nx)
{
    ENTER_ME("fmi2SetContinuousStates", ST_CONT);
    return (fmi2Status)eps_set_states(c, "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component instance, fmi2Real derivatives[], size_t nx)
{
    ENTER_ME("fmi2GetDerivatives", ME_EVAL);
    return (fmi2Status)eps_get_derivatives(c, "fmi2GetDerivatives", derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component instance, fmi2Real eventIndicators[], size_t ni)
{
    ENTER_ME("fmi2GetEventIndicators", ME_EVAL);
    return (fmi2Status)eps_get_event_indicators(c, "fmi2GetEventIndicators", eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component instance, fmi2Real x[], size_t nx)
{
    ENTER_ME("fmi2GetContinuousStates", ME_EVAL);
    return (fmi2Status)eps_get_states(c, "fmi2GetContinuousStates", x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component instance, fmi2Real x_nominal[], size_t nx)
{
    ENTER_ME("fmi2GetNominalsOfContinuousStates", ST_INSTANTIATED | ME_EVAL);
    return (fmi2Status)eps_get_nominals(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
}

/* ---- Co-Simulation -------------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    ENTER_CS("fmi2SetRealInputDerivatives", ST_INSTANTIATED | ST_INIT | ST_STEP);
    return (fmi2Status)eps_set_input_derivatives(c, "fmi2SetRealInputDerivatives", vr, nvr, order, value);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER_CS("fmi2GetRealOutputDerivatives", ST_STEP | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)eps_get_output_derivatives(c, "fmi2GetRealOutputDerivatives", vr, nvr, order, value);
}

fmi2Status fmi2DoStep(fmi2Component instance, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_CS("fmi2DoStep", ST_STEP);
    return (fmi2Status)eps_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component instance)
{
    ENTER_CS("fmi2CancelStep", ST_NONE);  /* only after fmi2Pending, which this FMU never returns */
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    ENTER_CS("fmi2GetStatus", ST_STEP | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)eps_unsupported(c, "fmi2GetStatus", "no asynchronous step: fmi2DoStep never returns fmi2Pending");
}

fmi2Status fmi2GetRealStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER_CS("fmi2GetRealStatus", ST_STEP | ST_TERMINATED | ST_ERROR);
    if (s != fmi2LastSuccessfulTime || !value)
        return (fmi2Status)eps_fail(c, "fmi2GetRealStatus: only fmi2LastSuccessfulTime with a non-NULL value");
    *value = c->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    ENTER_CS("fmi2GetIntegerStatus", ST_STEP | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)eps_unsupported(c, "fmi2GetIntegerStatus", "no integer status is defined");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER_CS("fmi2GetBooleanStatus", ST_STEP | ST_TERMINATED | ST_ERROR);
    if (s != fmi2Terminated || !value)
        return (fmi2Status)eps_fail(c, "fmi2GetBooleanStatus: only fmi2Terminated with a non-NULL value");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component instance, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    ENTER_CS("fmi2GetStringStatus", ST_STEP | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)eps_unsupported(c, "fmi2GetStringStatus", "no asynchronous step: no pending status");
}
