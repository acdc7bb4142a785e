/* FMI 3.0 entry points (Co-Simulation and Model Exchange in one binary) over the shared glue.
 *
 * As fmi2_glue.c: find the instance in the registry, check the interface and the FMI 3.0 state machine,
 * then call the shared implementation. Every fmi3Error has been logged and puts the instance into the
 * Error state (then only getters, FMU state functions, fmi3Reset and fmi3FreeInstance are accepted).
 * Scheduled Execution, clocks, configuration mode, directional/adjoint derivatives and intermediate
 * updates are not provided: their functions exist and return fmi3Error with a message.
 * The independent variable `time` has the value reference right after the model's variables.
 */
#include <stddef.h>

#include "fmi3Functions.h"
#include "eps_instance.h"
#include "eps_state.h"

#define ALL_STATES ST_ANY
#define GETTERS (ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define SET_FLOAT (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT)
#define SET_DISCRETE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT)
#define ME_EVAL (ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define TIME_VR ((long)eps_model.n_vars)

#define ENTER(fn, states) \
    EpsInstance *c = eps_lookup(instance); \
    if (!c || !eps_enter(c, fn, states)) return fmi3Error
#define ENTER_IF(fn, iface, states) \
    EpsInstance *c = eps_lookup(instance); \
    if (!c || !eps_need_iface(c, fn, iface) || !eps_enter(c, fn, states)) return fmi3Error
#define ENTER_ME(fn, states) ENTER_IF(fn, EPS_ME, states)
#define ENTER_CS(fn, states) ENTER_IF(fn, EPS_CS, states)

static void emit(const EpsInstance *c, EpsStatus status, const char *category, const char *message)
{
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)c->logger;
    if (log) log((fmi3InstanceEnvironment)c->env, (fmi3Status)status, category, message);
}

/* nValues must equal nValueReferences: every variable of these FMUs is a scalar */
static int scalars(EpsInstance *c, const char *fn, size_t nvr, size_t nValues)
{
    if (nvr == nValues) return 1;
    eps_fail(c, "%s: nValues = %zu but the %zu value references name scalars", fn, nValues, nvr);
    return 0;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    ENTER("fmi3SetDebugLogging", ALL_STATES);
    return (fmi3Status)eps_set_debug_logging(c, "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    return eps_instantiate(3, EPS_ME, instanceName, instantiationToken, emit, (EpsAnyFn)logMessage,
                           instanceEnvironment, loggingOn);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    EpsInstance *c = eps_instantiate(3, EPS_CS, instanceName, instantiationToken, emit, (EpsAnyFn)logMessage,
                                     instanceEnvironment, loggingOn);
    if (c) c->event_mode_used = eventModeUsed ? 1 : 0;
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU provides Co-Simulation and Model Exchange only");
    (void)instanceName;
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { eps_free_instance(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance;
    ENTER("fmi3EnterInitializationMode", ST_INSTANTIATED);
    if (eps_setup_experiment(c, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime) != EPS_OK)
        return fmi3Error;
    c->state = ST_INIT;
    c->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    ENTER("fmi3ExitInitializationMode", ST_INIT);
    return (fmi3Status)eps_exit_init(c, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    ENTER("fmi3EnterEventMode", ST_CONT | ST_STEP);
    if (c->iface == EPS_CS && !c->event_mode_used)
        return (fmi3Status)eps_fail(c, "fmi3EnterEventMode: instantiated with eventModeUsed = false");
    c->state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    ENTER("fmi3Terminate", ST_STEP | ST_EVENT | ST_CONT);
    c->state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    ENTER("fmi3Reset", ALL_STATES);
    eps_reset(c);
    return fmi3OK;
}

/* ---- variables ---------------------------------------------------------------------------------- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues)
{
    ENTER("fmi3GetFloat64", GETTERS);
    if (!scalars(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)eps_get_real(c, "fmi3GetFloat64", valueReferences, nValueReferences, values, TIME_VR);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues)
{
    ENTER("fmi3SetFloat64", SET_FLOAT);
    if (!scalars(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)eps_set_real(c, "fmi3SetFloat64", valueReferences, nValueReferences, values, TIME_VR);
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int64 values[], size_t nValues)
{
    ENTER("fmi3GetInt64", GETTERS);
    if (!scalars(c, "fmi3GetInt64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)eps_get_enum(c, "fmi3GetInt64", valueReferences, nValueReferences, values, NULL);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int64 values[], size_t nValues)
{
    ENTER("fmi3SetInt64", SET_DISCRETE);
    if (!scalars(c, "fmi3SetInt64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)eps_set_enum(c, "fmi3SetInt64", valueReferences, nValueReferences, values, NULL);
}

/* Types without variables in these FMUs: nothing to get or set (n = 0 is fine). */
#define NO_VARIABLES(NAME, TYPE, STATES, CONST) \
    fmi3Status fmi3##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, CONST TYPE values[], size_t nValues) \
    { \
        (void)values; \
        ENTER("fmi3" #NAME, STATES); \
        if (!scalars(c, "fmi3" #NAME, nValueReferences, nValues)) return fmi3Error; \
        return (fmi3Status)eps_no_variables(c, "fmi3" #NAME, #TYPE + 4, valueReferences, nValueReferences); \
    }

NO_VARIABLES(GetFloat32, fmi3Float32, GETTERS, )
NO_VARIABLES(GetInt8, fmi3Int8, GETTERS, )
NO_VARIABLES(GetUInt8, fmi3UInt8, GETTERS, )
NO_VARIABLES(GetInt16, fmi3Int16, GETTERS, )
NO_VARIABLES(GetUInt16, fmi3UInt16, GETTERS, )
NO_VARIABLES(GetInt32, fmi3Int32, GETTERS, )
NO_VARIABLES(GetUInt32, fmi3UInt32, GETTERS, )
NO_VARIABLES(GetUInt64, fmi3UInt64, GETTERS, )
NO_VARIABLES(GetBoolean, fmi3Boolean, GETTERS, )
NO_VARIABLES(GetString, fmi3String, GETTERS, )
NO_VARIABLES(SetFloat32, fmi3Float32, SET_FLOAT, const)
NO_VARIABLES(SetInt8, fmi3Int8, SET_DISCRETE, const)
NO_VARIABLES(SetUInt8, fmi3UInt8, SET_DISCRETE, const)
NO_VARIABLES(SetInt16, fmi3Int16, SET_DISCRETE, const)
NO_VARIABLES(SetUInt16, fmi3UInt16, SET_DISCRETE, const)
NO_VARIABLES(SetInt32, fmi3Int32, SET_DISCRETE, const)
NO_VARIABLES(SetUInt32, fmi3UInt32, SET_DISCRETE, const)
NO_VARIABLES(SetUInt64, fmi3UInt64, SET_DISCRETE, const)
NO_VARIABLES(SetBoolean, fmi3Boolean, SET_DISCRETE, const)
NO_VARIABLES(SetString, fmi3String, SET_DISCRETE, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values;
    ENTER("fmi3GetBinary", GETTERS);
    if (!scalars(c, "fmi3GetBinary", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)eps_no_variables(c, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values;
    ENTER("fmi3SetBinary", SET_DISCRETE);
    if (!scalars(c, "fmi3SetBinary", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)eps_no_variables(c, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[])
{
    (void)values;
    ENTER("fmi3GetClock", GETTERS);
    return (fmi3Status)eps_no_variables(c, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[])
{
    (void)values;
    ENTER("fmi3SetClock", SET_DISCRETE);
    return (fmi3Status)eps_no_variables(c, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ---- dependencies, FMU state, derivatives ------------------------------------------------------- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    ENTER("fmi3GetNumberOfVariableDependencies", ALL_STATES);
    return (fmi3Status)eps_unsupported(c, "fmi3GetNumberOfVariableDependencies",
                                       "not provided (providesPerElementDependencies=false); see ModelStructure");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    ENTER("fmi3GetVariableDependencies", ALL_STATES);
    return (fmi3Status)eps_unsupported(c, "fmi3GetVariableDependencies",
                                       "not provided (providesPerElementDependencies=false); see ModelStructure");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    ENTER("fmi3GetFMUState", ALL_STATES);
    return (fmi3Status)eps_get_fmu_state(c, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    ENTER("fmi3SetFMUState", ALL_STATES);
    return (fmi3Status)eps_set_fmu_state(c, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    ENTER("fmi3FreeFMUState", ALL_STATES);
    return (fmi3Status)eps_free_fmu_state(c, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    ENTER("fmi3SerializedFMUStateSize", ALL_STATES);
    return (fmi3Status)eps_serialized_size(c, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    ENTER("fmi3SerializeFMUState", ALL_STATES);
    return (fmi3Status)eps_serialize(c, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    ENTER("fmi3DeserializeFMUState", ALL_STATES);
    return (fmi3Status)eps_deserialize(c, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    ENTER("fmi3GetDirectionalDerivative", GETTERS);
    return (fmi3Status)eps_unsupported(c, "fmi3GetDirectionalDerivative",
                                       "not provided (providesDirectionalDerivatives=false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    ENTER("fmi3GetAdjointDerivative", GETTERS);
    return (fmi3Status)eps_unsupported(c, "fmi3GetAdjointDerivative", "not provided (providesAdjointDerivatives=false)");
}

/* ---- configuration mode and clocks: not provided ---------------------------------------------------- */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    ENTER("fmi3EnterConfigurationMode", ST_INSTANTIATED | ST_STEP | ST_EVENT);
    return (fmi3Status)eps_unsupported(c, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    ENTER("fmi3ExitConfigurationMode", ST_NONE);  /* Configuration Mode is never entered */
    return fmi3Error;
}

#define NO_CLOCKS(NAME, UNUSED, ...) \
    fmi3Status fmi3##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, __VA_ARGS__) \
    { \
        UNUSED; \
        ENTER("fmi3" #NAME, ALL_STATES); \
        return (fmi3Status)eps_no_variables(c, "fmi3" #NAME, "Clock", valueReferences, nValueReferences); \
    }

NO_CLOCKS(GetIntervalDecimal, ((void)intervals, (void)qualifiers), fmi3Float64 intervals[],
          fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(GetIntervalFraction, ((void)counters, (void)resolutions, (void)qualifiers), fmi3UInt64 counters[],
          fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(GetShiftDecimal, (void)shifts, fmi3Float64 shifts[])
NO_CLOCKS(GetShiftFraction, ((void)counters, (void)resolutions), fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NO_CLOCKS(SetIntervalDecimal, (void)intervals, const fmi3Float64 intervals[])
NO_CLOCKS(SetIntervalFraction, ((void)counters, (void)resolutions), const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])
NO_CLOCKS(SetShiftDecimal, (void)shifts, const fmi3Float64 shifts[])
NO_CLOCKS(SetShiftFraction, ((void)counters, (void)resolutions), const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    ENTER("fmi3EvaluateDiscreteStates", ALL_STATES);
    return (fmi3Status)eps_unsupported(c, "fmi3EvaluateDiscreteStates",
                                       "not provided (providesEvaluateDiscreteStates=false)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    ENTER("fmi3UpdateDiscreteStates", ST_EVENT);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return (fmi3Status)eps_fail(c, "fmi3UpdateDiscreteStates: an output argument is NULL");
    *discreteStatesNeedUpdate = fmi3False;  /* no discrete states, no events */
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---- Model Exchange -------------------------------------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    ENTER_ME("fmi3EnterContinuousTimeMode", ST_EVENT);
    c->state = ST_CONT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_ME("fmi3CompletedIntegratorStep", ST_CONT);
    if (!enterEventMode || !terminateSimulation)
        return (fmi3Status)eps_fail(c, "fmi3CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    ENTER_ME("fmi3SetTime", ST_EVENT | ST_CONT);
    return (fmi3Status)eps_set_time(c, "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    ENTER_ME("fmi3SetContinuousStates", ST_CONT);
    return (fmi3Status)eps_set_states(c, "fmi3SetContinuousStates", continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    ENTER_ME("fmi3GetContinuousStateDerivatives", ME_EVAL);
    return (fmi3Status)eps_get_derivatives(c, "fmi3GetContinuousStateDerivatives", derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    ENTER_ME("fmi3GetEventIndicators", ME_EVAL);
    return (fmi3Status)eps_get_event_indicators(c, "fmi3GetEventIndicators", eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    ENTER_ME("fmi3GetContinuousStates", ME_EVAL);
    return (fmi3Status)eps_get_states(c, "fmi3GetContinuousStates", continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    ENTER_ME("fmi3GetNominalsOfContinuousStates", ST_INSTANTIATED | ME_EVAL);
    return (fmi3Status)eps_get_nominals(c, "fmi3GetNominalsOfContinuousStates", nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    ENTER("fmi3GetNumberOfEventIndicators", ALL_STATES);
    if (!nEventIndicators) return (fmi3Status)eps_fail(c, "fmi3GetNumberOfEventIndicators: argument is NULL");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    ENTER("fmi3GetNumberOfContinuousStates", ALL_STATES);
    if (!nContinuousStates) return (fmi3Status)eps_fail(c, "fmi3GetNumberOfContinuousStates: argument is NULL");
    *nContinuousStates = c->m->n_states;
    return fmi3OK;
}

/* ---- Co-Simulation --------------------------------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    ENTER_CS("fmi3EnterStepMode", ST_EVENT);
    c->state = ST_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    ENTER_CS("fmi3GetOutputDerivatives", ST_STEP | ST_TERMINATED | ST_ERROR);
    if (nValues != nValueReferences)
        return (fmi3Status)eps_fail(c, "fmi3GetOutputDerivatives: nValues = %zu != nValueReferences = %zu", nValues,
                                    nValueReferences);
    return (fmi3Status)eps_get_output_derivatives(c, "fmi3GetOutputDerivatives", valueReferences, nValueReferences,
                                                  orders, values);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_CS("fmi3DoStep", ST_STEP);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)eps_fail(c, "fmi3DoStep: an output argument is NULL");
    if (eps_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize) != EPS_OK) return fmi3Error;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = c->time;
    return fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    ENTER("fmi3ActivateModelPartition", ST_NONE);  /* Scheduled Execution only */
    return fmi3Error;
}
