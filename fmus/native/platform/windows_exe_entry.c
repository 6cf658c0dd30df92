/* The entry point of the project's Windows console programs (the conformance test hosts;
 * fmus/windows_runtime.py), in place of mingw-w64's: main's arguments from the Universal C
 * Runtime, and exit() (which flushes stdout) with main's status. */
#include <corecrt_startup.h>
#include <stdint.h>
#include <stdlib.h>

int main(int argc, char **argv);
void __main(void);
int mainCRTStartup(void);

/* as mingw-w64's startup: a C function given a bad argument returns its error (EINVAL)
 * rather than ending the process */
static void ignore_invalid_parameter(const wchar_t *expression, const wchar_t *function,
                                     const wchar_t *file, unsigned line, uintptr_t reserved)
{
    (void)expression;
    (void)function;
    (void)file;
    (void)line;
    (void)reserved;
}

/* mingw compilers call this at the start of main to run C++ constructors: a C program has
 * none */
void __main(void) {}

int mainCRTStartup(void)
{
    _set_invalid_parameter_handler(ignore_invalid_parameter);
    _set_app_type(_crt_console_app);
    if (_configure_narrow_argv(_crt_argv_unexpanded_arguments) != 0 ||
        _initialize_narrow_environment() != 0)
        abort();
    exit(main(*__p___argc(), *__p___argv()));
}
