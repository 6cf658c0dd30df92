/* Force-included (-include) in every Windows compile (fmus/windows_runtime.py): the binaries
 * link the Universal C Runtime's DLLs without mingw-w64's static runtime, which is where the
 * classification macros of mingw-w64's <math.h> send their calls (__isnan, __fpclassify).
 * Here they are the compiler's builtins, as glibc's <math.h> makes them: the same answers,
 * from the bits of the number, with no call. */
#ifndef AFCAFL_WINDOWS_UCRT_H
#define AFCAFL_WINDOWS_UCRT_H
#include <math.h>

#undef fpclassify
#undef isfinite
#undef isinf
#undef isnan
#undef isnormal
#undef signbit
#define fpclassify(x) __builtin_fpclassify(FP_NAN, FP_INFINITE, FP_NORMAL, FP_SUBNORMAL, \
                                           FP_ZERO, (x))
#define isfinite(x) __builtin_isfinite(x)
#define isinf(x) __builtin_isinf(x)
#define isnan(x) __builtin_isnan(x)
#define isnormal(x) __builtin_isnormal(x)
#define signbit(x) __builtin_signbit(x)
#endif
