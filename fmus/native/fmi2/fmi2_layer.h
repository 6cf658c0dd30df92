/*
 * The project's one FMI 2.0 layer (Co-Simulation and Model Exchange), shared by every FMU it builds (in the spirit
 * of the Reference-FMUs' src/fmi2Functions.c): the fmi2* functions, the state machine and
 * call-sequence checks, logging (errors and warnings reach the host with debug logging off),
 * the fixed/tunable parameter rules (from per-variable access masks), the declared range of
 * every set (finite, min, max), lazy outputs, the fmuGUID check, FMU state
 * get/set/free/serialize (one checked byte format for every model, a registry of live states
 * freed with their instance), fmi2Reset, the reading of files named by a parameter
 * (fmi_read_file), and the rules of every message that reaches the host (UTF-8, one line, at
 * most FMI_MESSAGE_MAX bytes).
 *
 * A model is a set of hooks (FmiModelHooks) linked into the same binary:
 *   - fmus/native/python/pyfmi2.c: the bridge to a Python model (fmus/model.py's FmuModel; its
 *     FMU state a Python object behind the state hooks);
 *   - fmus/native/models/<Model>.c: the standalone C models (plant/, controller/native/; the
 *     FMU state one plain struct the layer copies, FmiModelInfo.state).
 * The layer owns no model data: the model hands it its value buffers and their access masks
 * at instantiation and keeps everything else in its own per-instance object. Everything is
 * per instance; the only process-wide data is the registry of live FMU states (locked).
 */
#ifndef AFCAFL_FMI2_LAYER_H
#define AFCAFL_FMI2_LAYER_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Bits of a variable's access mask (the same numbers as fmus/variables.py): settable in
 * which state, and two facts from the ModelStructure that let a get skip refreshing. */
#define FMI_SET_INSTANTIATED 1
#define FMI_SET_INIT 2
#define FMI_SET_STEP 4
#define FMI_IS_INPUT 8         /* a new value stales only the outputs with feedthrough */
#define FMI_NO_FEEDTHROUGH 16  /* does not depend on the inputs while stepping */
#define FMI_FINITE 32          /* a set of NaN or an infinity is refused (Reals) */

/* Declared ranges. Every fmi2SetReal / fmi2SetInteger is checked against the variable's
 * access mask (FMI_FINITE) and its min / max (the model description's attributes) before
 * any value is stored: a value outside is fmi2Error with one line naming the variable and
 * the value ("fmi2SetReal: Kt = nan is not finite", "fmi2SetReal: step_s = -1.0 is below
 * its minimum 0.0"), and none of the call's values is stored. The instance is not ended by
 * such a refusal (nor by any other refused set): its state and values are those before the
 * call, and the host may set a valid value and go on. A model therefore never sees a value
 * outside its declared range; what a range cannot say (strictly positive, relations
 * between parameters) the model checks at initialization. */

typedef struct FmiInstance FmiInstance; /* the layer's per-instance object (opaque) */

/* What a model tells the layer at instantiation. The arrays belong to the model and must stay
 * valid (and in place) until free_model; the values are read and written by the layer
 * directly (fmi2Get/SetReal are copies into and out of `reals`). */
typedef struct {
    double *reals;                       /* Real values, indexed by value reference */
    size_t nReals;
    const unsigned char *realAccess;     /* nReals access masks */
    const char *const *realNames;        /* nReals names, for messages ("q[1]"); NULL (here
                                            and for the other types): messages give the
                                            value reference */
    const double *realMin, *realMax;     /* nReals bounds (-INFINITY / INFINITY: none);
                                            NULL: no bounds */
    fmi2Integer *ints;
    size_t nInts;
    const unsigned char *intAccess;
    const char *const *intNames;
    const fmi2Integer *intMin, *intMax;  /* nInts bounds (INT_MIN / INT_MAX: none); NULL:
                                            no bounds */
    size_t nStrings;                     /* String values live in the model (hooks below) */
    const unsigned char *stringAccess;
    const char *const *stringNames;
    size_t nBooleans;                    /* none today; the hooks may be NULL when 0 */
    const unsigned char *booleanAccess;
    const char *const *booleanNames;
    const char *const *logCategories;    /* the model description's categories, NULL-ended */
    int eagerOutputs;                    /* do_step leaves the outputs of the new state in
                                            `reals`: no refresh before the next get */
    const char *modelIdentifier;         /* written into (and checked in) a serialized state */
    /* The model's FMU state: one plain struct (its buffers above included) of fixed-width
     * fields (int32_t, uint32_t, int64_t, double, char arrays; no long, size_t or pointer, so
     * that its bytes mean the same on every platform). The layer saves, restores, serializes
     * and frees states by copying these bytes. NULL: the state hooks below instead. */
    void *state;
    size_t stateSize;
    /* Model Exchange (a model that offers it has the continuous-state hooks below): its
     * nStates continuous states and their derivatives as Real value references, in the
     * order of the state hooks' arrays (the model description's <Derivatives>); the layer
     * reads them for directional derivatives. 0: Co-Simulation only. */
    size_t nStates;
    const unsigned int *stateRefs, *derivativeRefs;
    /* The model description's start values of `reals` and `ints` (nReals, nInts): the layer
     * writes them into the buffers (fmi_write_starts) when the model hands them over and at
     * fmi2Reset, before the reset hook. NULL: the model writes its own. */
    const double *realStarts;
    const fmi2Integer *intStarts;
} FmiModelInfo;

/* What a model's event update did (FmiModelHooks.update_discrete): the layer turns it into
 * the FMI version's event information. */
typedef struct {
    int statesChanged;        /* it changed the continuous states (a re-initialization) */
    int nextEventDefined;     /* nextEventTime is the next time event */
    double nextEventTime;
    int terminate;            /* the model asks the host to stop */
} FmiEventUpdate;

/* The model's hooks. Each returns an FMI status and logs why when it is not fmi2OK (with
 * fmi_log); the layer changes the FMI state from the status. A NULL hook is "nothing to do"
 * (for the optional ones marked so; without another, fmi2Instantiate fails naming it).
 * `m` is what instantiate returned. */
typedef struct {
    /* Create the model for an instance: fill *info, return the model, or NULL after logging
     * why. `resources` is the decoded path of fmuResourceLocation. */
    void *(*instantiate)(FmiInstance *inst, const char *resources, FmiModelInfo *info);
    void (*free_model)(void *m);

    fmi2Status (*setup_experiment)(void *m, double start, int stopDefined, double stop,
                                   int toleranceDefined, double tolerance); /* optional */
    /* validate the parameters (fmi2Error with one line naming the parameter) and set the
     * state from them; called on entering and on exiting initialization mode */
    fmi2Status (*enter_initialization)(void *m);
    fmi2Status (*exit_initialization)(void *m);
    /* write the outputs of the current state, inputs and parameters into the buffers (in
     * initialization mode the parameters may have changed: re-validate them) */
    fmi2Status (*refresh)(void *m);
    /* advance from t by h with the inputs held; fmi2Discard keeps the state (a rejected step) */
    fmi2Status (*do_step)(void *m, double t, double h);
    fmi2Status (*terminate)(void *m);                                       /* optional */
    /* back to a new instance's values (start values in the buffers, state cleared) */
    fmi2Status (*reset)(void *m);

    /* Strings and Booleans: the layer has checked the value references and (for sets) that
     * each may be set now; get_strings' pointers stay valid until the next call. */
    fmi2Status (*get_strings)(void *m, const fmi2ValueReference vr[], size_t n,
                              fmi2String value[]);
    fmi2Status (*set_strings)(void *m, const fmi2ValueReference vr[], size_t n,
                              const fmi2String value[]);
    fmi2Status (*get_booleans)(void *m, const fmi2ValueReference vr[], size_t n,
                               fmi2Boolean value[]);                       /* optional */
    fmi2Status (*set_booleans)(void *m, const fmi2ValueReference vr[], size_t n,
                               const fmi2Boolean value[]);                 /* optional */

    /* FMU state of a model with info.state (both optional).
     * check_state: a deserialized state (stateSize bytes, its header and checksum already
     * checked) may be used: fmi2Error with one line when a field used as an index, a loop
     * bound, a divisor or a choice is out of range (a host can recompute a checksum);
     * it must not change the model. state_restored: the layer has copied a state into
     * info.state; bind what is not part of it (fmi2Error: the layer puts the previous state
     * back). */
    fmi2Status (*check_state)(void *m, const void *state);
    fmi2Status (*state_restored)(void *m);

    /* FMU state of a model without info.state (the Python bridge: its state is a Python
     * object). save: a new snapshot of everything (buffers included) in *blob; restore: set
     * it (the layer restores its own FMI state and time); the layer frees a blob with
     * free_state. serialize: the blob as bytes (malloc'ed, freed by the layer); deserialize:
     * a new blob from bytes (a bad one: fmi2Error, logged in one line). A blob must not point
     * into the model: one instance may restore another's (of the same GUID). The layer wraps
     * the bytes in its own header and checksum and checks them before deserialize sees them. */
    fmi2Status (*save_state)(void *m, void **blob);
    fmi2Status (*restore_state)(void *m, const void *blob);
    void (*free_state)(void *blob);
    fmi2Status (*serialize)(void *m, const void *blob, unsigned char **bytes, size_t *size);
    fmi2Status (*deserialize)(void *m, const unsigned char *bytes, size_t size, void **blob);

    /* Model Exchange (optional: a model without get_derivatives offers Co-Simulation
     * alone). The layer owns the interface's modes and call-sequence checks; the model holds
     * the physics. n is info.nStates. get_states / set_states: the continuous states in the
     * order of info.stateRefs (set_states sees finite values only; it leaves the outputs to
     * the next refresh); get_derivatives: their derivatives at the FMU's time (fmi_time), the
     * states set and the inputs held; nominals (optional, 1.0 each without it): the states'
     * typical magnitudes; update_discrete (optional: no discrete state without it): at an
     * event at the FMU's time, the discrete states (samplers, held outputs) updated, what
     * changed and the next time event in *e (zeroed by the layer). A model whose refresh
     * differs between the interfaces asks fmi_model_exchange. */
    fmi2Status (*get_states)(void *m, double x[]);
    fmi2Status (*set_states)(void *m, const double x[]);
    fmi2Status (*get_derivatives)(void *m, double dx[]);
    fmi2Status (*nominals)(void *m, double x[]);
    fmi2Status (*update_discrete)(void *m, FmiEventUpdate *e);

    /* The FMU's GUID: fmi2Instantiate refuses another before the model is made. NULL for a
     * binary that serves several FMUs (the Python bridge: its bootstrap checks the GUID
     * against the FMU's resources). */
    const char *guid;
} FmiModelHooks;

/* The hooks of the model linked into this binary (one per binary). */
extern const FmiModelHooks fmi_model_hooks;

/* For the model: log through the host's logger. fmi2OK messages reach the host only when
 * debug logging is on for `category` (NULL: by status: logEvents, logStatusWarning, ...);
 * others always. The text is made safe for every host (host_text.h): valid UTF-8,
 * one line, at most FMI_MESSAGE_MAX bytes, no bare '%'. */
void fmi_log(FmiInstance *inst, fmi2Status status, const char *category,
             const char *fmt, ...)
#ifdef __GNUC__
    __attribute__((format(printf, 4, 5)))
#endif
    ;
double fmi_time(const FmiInstance *inst);          /* the FMU's current time (s) */
const char *fmi_instance_name(const FmiInstance *inst);
/* the decoded path of fmuResourceLocation, alive as long as the instance */
const char *fmi_resources(const FmiInstance *inst);
/* the start values of *info (realStarts, intStarts) into its buffers */
void fmi_write_starts(const FmiModelInfo *info);
/* Python's repr of a float (0.1, 800.0, 1e-05, inf, nan) and of a str ('a/b.fis'), for
 * messages that read as the Python FMUs' do */
void fmi_repr_double(double v, char *out, size_t size);
void fmi_repr_str(const char *s, char *out, size_t size);

/* Files named by a parameter (untrusted: any path a host sets). The regular file at `path`
 * read whole into *text (malloc'ed, NUL-terminated, *len bytes), at most `max_bytes`: the
 * file is opened without blocking (a FIFO cannot hang the host), its type and size checked
 * on the descriptor before any byte is read, and the read bounded. Returns 0; or, with one
 * line in err starting with the path, the errno of an OS failure ("PATH: cannot read:
 * [Errno 2] No such file or directory: 'PATH'", Python's wording; a directory is EISDIR) or
 * -1 for a file refused (not a regular file, more than max_bytes). */
#define FMI_FILE_MAX_BYTES (16u << 20)
int fmi_read_file(const char *path, size_t max_bytes, char **text, size_t *len, char *err,
                  size_t err_size);
const char *fmi_guid(const FmiInstance *inst);
/* 1 in initialization mode (a refresh must re-validate the parameters) */
int fmi_in_initialization(const FmiInstance *inst);
/* 1 once initialization mode was exited (not instantiated, not in initialization mode: what
 * an FMU state restored or fmi2Reset made of the instance included) */
int fmi_initialized(const FmiInstance *inst);
/* 1 when the instance was made for Model Exchange (known from instantiate on) */
int fmi_model_exchange(const FmiInstance *inst);

#ifdef __cplusplus
}
#endif

#endif
