/*
 * The FMI 3.0 front end (fmi3_layer.c; Co-Simulation, and Model Exchange where the model has
 * it): the fmi3* functions as a thin
 * translation onto the project's one FMI layer (fmus/native/fmi2/fmi2_layer.h), which keeps
 * every FMI rule: the state machine, the access and range checks, the FMU state format, the
 * messages, the files named by a parameter. The same model files run under both; in an FMI
 * 3.0 binary the FMI 2.0 layer's functions carry FMI2_FUNCTION_PREFIX and stay hidden, so
 * that only the fmi3* functions are exported.
 *
 * What this front end adds is what FMI 3.0 says differently: one value reference per
 * variable of any type (an array's one value reference stands for its elements, which are
 * consecutive FMI 2.0 value references), Float64 / Int32 / Enumeration (through Int64) /
 * String access, the instantiationToken, a resource path instead of a URI, the logger's
 * signature, fmi3DoStep's and fmi3UpdateDiscreteStates' out-arguments. The table of the
 * model's value references is generated from its Var records (fmus/fmi3_description.py,
 * <Model>_fmi3_variables.c).
 */
#ifndef AFCAFL_FMI3_LAYER_H
#define AFCAFL_FMI3_LAYER_H

#include <stddef.h>

/* what an FMI 3.0 value reference is, and how the front end reaches its values */
typedef enum {
    FMI3_TIME,        /* the independent variable: the FMI 2.0 layer's time */
    FMI3_FLOAT64,     /* FMI 2.0 Reals */
    FMI3_INT32,       /* FMI 2.0 Integers */
    FMI3_ENUMERATION, /* FMI 2.0 Integers with choices: fmi3Get/SetInt64 */
    FMI3_STRING,
    FMI3_BOOLEAN
} Fmi3Type;

typedef struct {
    Fmi3Type type;
    unsigned first;   /* the FMI 2.0 value reference of its first element */
    unsigned size;    /* its number of elements (1: a scalar) */
    const char *name;
} Fmi3Variable;

/* an unknown of the ModelStructure and its knowns (whole variables, by value reference) */
typedef struct {
    unsigned vr;
    unsigned nKnowns;
    const unsigned *knowns;
} Fmi3Dependencies;

typedef struct {
    const char *instantiationToken; /* of the FMI 3.0 modelDescription.xml */
    const char *fmi2Guid;           /* what the model's hooks were generated with */
    const Fmi3Variable *variables;  /* by FMI 3.0 value reference */
    size_t nVariables;
    size_t nContinuousStates;       /* Model Exchange: its <ContinuousStateDerivative>s'
                                       elements (0: Co-Simulation only) */
    /* the modelDescription's ModelStructure: after initialization (<Output>,
     * <ContinuousStateDerivative>) and before (<InitialUnknown>) */
    const Fmi3Dependencies *runtime, *initial;
    size_t nRuntime, nInitial;
} Fmi3Model;

/* the model's table, generated beside it (<Model>_fmi3_variables.c) */
extern const Fmi3Model fmi3_model;

#endif
