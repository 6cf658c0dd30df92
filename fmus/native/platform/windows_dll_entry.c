/* The entry point of the Windows DLLs (fmus/windows_runtime.py). They link the Universal C
 * Runtime's DLLs, which set themselves up when loaded, and not mingw-w64's startup code,
 * whose entry point runs C++ constructors, atexit tables and TLS callbacks: a C FMU has
 * none, so loading and unloading need nothing. */
#define WIN32_LEAN_AND_MEAN
#include <windows.h>

BOOL WINAPI DllMainCRTStartup(HINSTANCE dll, DWORD reason, LPVOID reserved);

BOOL WINAPI DllMainCRTStartup(HINSTANCE dll, DWORD reason, LPVOID reserved)
{
    (void)dll;
    (void)reason;
    (void)reserved;
    return TRUE;
}
