/* An FMI 3.0 Co-Simulation instance seen through the FMI 2.0 calls of the master's step loop
 * (coupling.c): fmi2GetReal, fmi2SetReal, fmi2DoStep and fmi2GetRealOutputDerivatives with their
 * FMI 2.0 signatures, on an fmi3_adapter (cosim.fmi3 fills it with the FMU's fmi3 functions) in
 * place of the component. The loop then runs FMI 2.0 and FMI 3.0 FMUs alike, one code.
 * fmi2SetRealInputDerivatives has no FMI 3.0 counterpart: refused (the master does not ramp the
 * inputs of an FMU that cannot interpolate them, canInterpolateInputs being false). */
#include <stdbool.h>
#include <stddef.h>

#include "fmi2Functions.h"
#include "fmi3FunctionTypes.h"

#define FMI3_ADAPTER_API __attribute__((visibility("default")))
#define CHUNK 64

typedef struct {
    fmi3Instance instance;
    fmi3GetFloat64TYPE *get_float64;
    fmi3SetFloat64TYPE *set_float64;
    fmi3DoStepTYPE *do_step;
    fmi3GetOutputDerivativesTYPE *get_output_derivatives;
} fmi3_adapter;

FMI3_ADAPTER_API fmi2Status fmi3_adapter_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                  fmi2Real values[])
{
    const fmi3_adapter *a = (const fmi3_adapter *)c;
    return (fmi2Status)a->get_float64(a->instance, vr, n, values, n);
}

FMI3_ADAPTER_API fmi2Status fmi3_adapter_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                  const fmi2Real values[])
{
    const fmi3_adapter *a = (const fmi3_adapter *)c;
    return (fmi2Status)a->set_float64(a->instance, vr, n, values, n);
}

/* An FMU asking for event handling, to terminate or returning early has not made the step FMI 2.0
 * means (the project's FMUs do none of these): an error. */
FMI3_ADAPTER_API fmi2Status fmi3_adapter_do_step(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    const fmi3_adapter *a = (const fmi3_adapter *)c;
    bool event = false, terminate = false, early = false;
    fmi3Float64 reached = t;
    const fmi3Status status = a->do_step(a->instance, t, h, no_set_prior != fmi2False, &event, &terminate, &early,
                                         &reached);
    if (status <= fmi3Warning && (event || terminate || early)) {
        return fmi2Error;
    }
    return (fmi2Status)status;
}

FMI3_ADAPTER_API fmi2Status fmi3_adapter_get_output_derivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                                size_t n, const fmi2Integer order[], fmi2Real values[])
{
    const fmi3_adapter *a = (const fmi3_adapter *)c;
    fmi3Int32 orders[CHUNK];
    size_t done, i;
    for (done = 0; done < n; done += CHUNK) {
        const size_t count = n - done < CHUNK ? n - done : CHUNK;
        fmi3Status status;
        for (i = 0; i < count; ++i) {
            orders[i] = (fmi3Int32)order[done + i];
        }
        status = a->get_output_derivatives(a->instance, vr + done, count, orders, values + done, count);
        if (status > fmi3Warning) {
            return (fmi2Status)status;
        }
    }
    return fmi2OK;
}

FMI3_ADAPTER_API fmi2Status fmi3_adapter_set_input_derivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                               size_t n, const fmi2Integer order[],
                                                               const fmi2Real values[])
{
    (void)c, (void)vr, (void)n, (void)order, (void)values;
    return fmi2Error;
}
