/*
 * fmi_unsupported.h - the stubs of refused FMI functions, for either version (included by
 * fmi2_unsupported.h and fmi3_unsupported.h, which list the functions neither the compiled
 * blocks nor fascdf's pythonfmu runtime offer, and by the compiled blocks for FMU states).
 */
#ifndef FASCDF_FMI_UNSUPPORTED_H
#define FASCDF_FMI_UNSUPPORTED_H

/* Status name parameters { refusal(instance, "name", why) }: the parameters as the standard
   names them, the instance one `instance`, then a (void) cast of every other parameter (C99
   has no unnamed parameters, and -Wextra -Werror refuses unused ones). */
#define FMI_DEFINE_UNSUPPORTED(Status, refusal, name, why, parameters, ...)                  \
    Status name parameters                                                                  \
    {                                                                                       \
        (void)0, __VA_ARGS__;                                                               \
        return refusal(instance, #name, why);                                               \
    }

/* The six FMU-state functions of FMI 2 (fmiX fmi2, St FMUstate, Deserialize DeSerialize) or
   FMI 3 (fmi3, FMUState, Deserialize) as stubs: get, set and free refused with why_state,
   the (de)serialisation with why_serialization. */
#define FMI_DEFINE_NO_FMU_STATE(fmiX, InstanceType, refusal, St, Deserialize, why_state, why_serialization)     \
    FMI_DEFINE_UNSUPPORTED(fmiX##Status, refusal, fmiX##Get##St, why_state,                                      \
                           (InstanceType instance, fmiX##St *FMUState), (void)FMUState)                          \
    FMI_DEFINE_UNSUPPORTED(fmiX##Status, refusal, fmiX##Set##St, why_state,                                      \
                           (InstanceType instance, fmiX##St FMUState), (void)FMUState)                           \
    FMI_DEFINE_UNSUPPORTED(fmiX##Status, refusal, fmiX##Free##St, why_state,                                     \
                           (InstanceType instance, fmiX##St *FMUState), (void)FMUState)                          \
    FMI_DEFINE_UNSUPPORTED(fmiX##Status, refusal, fmiX##Serialized##St##Size, why_serialization,                 \
                           (InstanceType instance, fmiX##St FMUState, size_t *size), (void)FMUState, (void)size) \
    FMI_DEFINE_UNSUPPORTED(fmiX##Status, refusal, fmiX##Serialize##St, why_serialization,                        \
                           (InstanceType instance, fmiX##St FMUState, fmiX##Byte serializedState[], size_t size), \
                           (void)FMUState, (void)serializedState, (void)size)                                    \
    FMI_DEFINE_UNSUPPORTED(fmiX##Status, refusal, fmiX##Deserialize##St, why_serialization,                      \
                           (InstanceType instance, const fmiX##Byte serializedState[], size_t size,              \
                            fmiX##St *FMUState), (void)serializedState, (void)size, (void)FMUState)

#endif
