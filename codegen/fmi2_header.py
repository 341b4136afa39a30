"""The FMI 2.0 types and entry points the exported FMUs implement (``lfjc export --fmu``).

Written from the FMI 2.0.4 standard (Modelica Association, fmi-standard.org), section 2.1.2
(platform types), 2.1.3 (status and callbacks) and 4.2 (co-simulation): the names, types and
argument lists an importer looks up in the FMU's shared library. Only what a co-simulation
FMU exports is declared; a source-code importer may use its own ``fmi2Functions.h``
instead, as the declarations are the standard's.
"""

from __future__ import annotations

HEADER = r"""/* FMI 2.0 co-simulation interface: the types and functions of the FMI 2.0.4 standard
 * (fmi-standard.org, sections 2.1 and 4.2), as exported by this FMU. */
#ifndef LFJC_FMI2_H
#define LFJC_FMI2_H

#include <stddef.h>

#if defined(_WIN32)
#define LFJC_FMI2_EXPORT __declspec(dllexport)
#else
#define LFJC_FMI2_EXPORT __attribute__((visibility("default")))
#endif

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define LFJC_FMI2_API(ret) LFJC_FMI2_EXPORT ret

LFJC_FMI2_API(const char *) fmi2GetTypesPlatform(void);
LFJC_FMI2_API(const char *) fmi2GetVersion(void);
LFJC_FMI2_API(fmi2Status) fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                              const fmi2String categories[]);
LFJC_FMI2_API(fmi2Component) fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                             fmi2String fmuResourceLocation,
                                             const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                             fmi2Boolean loggingOn);
LFJC_FMI2_API(void) fmi2FreeInstance(fmi2Component c);
LFJC_FMI2_API(fmi2Status) fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                              fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime);
LFJC_FMI2_API(fmi2Status) fmi2EnterInitializationMode(fmi2Component c);
LFJC_FMI2_API(fmi2Status) fmi2ExitInitializationMode(fmi2Component c);
LFJC_FMI2_API(fmi2Status) fmi2Terminate(fmi2Component c);
LFJC_FMI2_API(fmi2Status) fmi2Reset(fmi2Component c);
LFJC_FMI2_API(fmi2Status) fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]);
LFJC_FMI2_API(fmi2Status) fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                         fmi2Integer value[]);
LFJC_FMI2_API(fmi2Status) fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                         fmi2Boolean value[]);
LFJC_FMI2_API(fmi2Status) fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        fmi2String value[]);
LFJC_FMI2_API(fmi2Status) fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Real value[]);
LFJC_FMI2_API(fmi2Status) fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                         const fmi2Integer value[]);
LFJC_FMI2_API(fmi2Status) fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                         const fmi2Boolean value[]);
LFJC_FMI2_API(fmi2Status) fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2String value[]);
LFJC_FMI2_API(fmi2Status) fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state);
LFJC_FMI2_API(fmi2Status) fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state);
LFJC_FMI2_API(fmi2Status) fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state);
LFJC_FMI2_API(fmi2Status) fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size);
LFJC_FMI2_API(fmi2Status) fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                                size_t size);
LFJC_FMI2_API(fmi2Status) fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                                  fmi2FMUstate *state);
LFJC_FMI2_API(fmi2Status) fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                       size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                       size_t nKnown, const fmi2Real dvKnown[],
                                                       fmi2Real dvUnknown[]);
LFJC_FMI2_API(fmi2Status) fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                      const fmi2Integer order[], const fmi2Real value[]);
LFJC_FMI2_API(fmi2Status) fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                       const fmi2Integer order[], fmi2Real value[]);
LFJC_FMI2_API(fmi2Status) fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                     fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint);
LFJC_FMI2_API(fmi2Status) fmi2CancelStep(fmi2Component c);
LFJC_FMI2_API(fmi2Status) fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value);
LFJC_FMI2_API(fmi2Status) fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value);
LFJC_FMI2_API(fmi2Status) fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value);
LFJC_FMI2_API(fmi2Status) fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value);
LFJC_FMI2_API(fmi2Status) fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value);

#endif /* LFJC_FMI2_H */
"""
