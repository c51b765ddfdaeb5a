/* fmu.c: the FMI 2.0 co-simulation interface of the exported controller (see modelDescription.xml).
 *
 * Real value references: 0 .. MMNARX_N_MEASUREMENTS-1 the measurements (inputs, in the order of
 * mmnarx_controller.h), then r (input), then r_ahead_1 .. r_ahead_MMNARX_PREVIEW (inputs: the
 * reference 1 .. MMNARX_PREVIEW samples ahead), then u (output). Integer value reference 0: the
 * parameter preview, how many of the r_ahead inputs the step reads (0: the reference is held).
 * Each fmi2DoStep is one controller sample: it computes u from the inputs set before it.
 */
#include "fmi2.h"
#include "mmnarx_controller.h"

#define MM_GUID "@GUID@"
#define MM_N_INPUTS (MMNARX_N_MEASUREMENTS + 1 + MMNARX_PREVIEW)
#define MM_VR_U MM_N_INPUTS

typedef struct {
    mmnarx_state state;
    double inputs[MM_N_INPUTS];
    double u;
    int preview;
    int terminated;
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory free_memory;
    fmi2ComponentEnvironment environment;
    fmi2String name;
} mm_instance;

static void mm_log(mm_instance *m, fmi2Status status, const char *message)
{
    if (m->logger) {
        m->logger(m->environment, m->name, status, "error", "%s", message);
    }
}

static void mm_reset(mm_instance *m)
{
    int i;
    mmnarx_init(&m->state);
    for (i = 0; i < MM_N_INPUTS; i++) {
        m->inputs[i] = 0.0;
    }
    m->u = m->state.last_u;
    m->terminated = 0;
}

const char *fmi2GetTypesPlatform(void)
{
    return "default";
}

const char *fmi2GetVersion(void)
{
    return "2.0";
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)c;
    (void)loggingOn;
    (void)nCategories;
    (void)categories;
    return fmi2OK;
}

static int mm_same(const char *a, const char *b)
{
    while (*a && *a == *b) {
        a++;
        b++;
    }
    return *a == *b;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    mm_instance *m;
    (void)fmuResourceLocation;
    (void)visible;
    (void)loggingOn;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) {
        return NULL;
    }
    if (fmuType != fmi2CoSimulation || !fmuGUID || !mm_same(fmuGUID, MM_GUID)) {
        if (functions->logger) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "error",
                              "%s", "this FMU is co-simulation only, and of another GUID");
        }
        return NULL;
    }
    m = (mm_instance *)functions->allocateMemory(1, sizeof(mm_instance));
    if (!m) {
        return NULL;
    }
    m->logger = functions->logger;
    m->free_memory = functions->freeMemory;
    m->environment = functions->componentEnvironment;
    m->name = instanceName;
    m->preview = 0;
    mm_reset(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c)
{
    mm_instance *m = (mm_instance *)c;
    if (m) {
        m->free_memory(m);
    }
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)startTime;
    (void)stopTimeDefined;
    (void)stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ((mm_instance *)c)->terminated = 1;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    mm_reset((mm_instance *)c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    mm_instance *m = (mm_instance *)c;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] < MM_N_INPUTS) {
            value[i] = m->inputs[vr[i]];
        } else if (vr[i] == MM_VR_U) {
            value[i] = m->u;
        } else {
            mm_log(m, fmi2Error, "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    mm_instance *m = (mm_instance *)c;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= MM_N_INPUTS) {
            mm_log(m, fmi2Error, "fmi2SetReal: not an input");
            return fmi2Error;
        }
        m->inputs[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    mm_instance *m = (mm_instance *)c;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != 0) {
            mm_log(m, fmi2Error, "fmi2GetInteger: unknown value reference");
            return fmi2Error;
        }
        value[i] = m->preview;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    mm_instance *m = (mm_instance *)c;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != 0 || value[i] < 0 || value[i] > MMNARX_PREVIEW) {
            mm_log(m, fmi2Error, "fmi2SetInteger: preview must lie in [0, MMNARX_PREVIEW]");
            return fmi2Error;
        }
        m->preview = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : (mm_log((mm_instance *)c, fmi2Error, "no Boolean variables"), fmi2Error);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : (mm_log((mm_instance *)c, fmi2Error, "no Boolean variables"), fmi2Error);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : (mm_log((mm_instance *)c, fmi2Error, "no String variables"), fmi2Error);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : (mm_log((mm_instance *)c, fmi2Error, "no String variables"), fmi2Error);
}

static fmi2Status mm_unsupported(fmi2Component c, const char *what)
{
    mm_log((mm_instance *)c, fmi2Error, what);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return mm_unsupported(c, "canGetAndSetFMUstate is false");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return mm_unsupported(c, "canGetAndSetFMUstate is false");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return mm_unsupported(c, "canGetAndSetFMUstate is false");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    (void)size;
    return mm_unsupported(c, "canSerializeFMUstate is false");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return mm_unsupported(c, "canSerializeFMUstate is false");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return mm_unsupported(c, "canSerializeFMUstate is false");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return mm_unsupported(c, "providesDirectionalDerivative is false");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return mm_unsupported(c, "canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return mm_unsupported(c, "maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    mm_instance *m = (mm_instance *)c;
    (void)currentCommunicationPoint;
    (void)communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m->terminated) {
        return mm_unsupported(c, "fmi2DoStep after fmi2Terminate");
    }
    m->u = mmnarx_step_preview(&m->state, m->inputs, &m->inputs[MMNARX_N_MEASUREMENTS],
                               1 + m->preview);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return mm_unsupported(c, "fmi2DoStep never returns fmi2Pending");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return mm_unsupported(c, "fmi2GetStatus: no asynchronous step");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    (void)s;
    (void)value;
    return mm_unsupported(c, "fmi2GetRealStatus: no asynchronous step");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return mm_unsupported(c, "fmi2GetIntegerStatus: no asynchronous step");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    (void)value;
    return mm_unsupported(c, "fmi2GetBooleanStatus: no asynchronous step");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return mm_unsupported(c, "fmi2GetStringStatus: no asynchronous step");
}
