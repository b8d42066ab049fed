/* Wine 8 (Debian 12) lacks bcryptprimitives.dll, which every Windows 10+ has and Rust's
 * standard library imports ProcessPrng from. This stand-in, for the Wine test only, fills the
 * buffer from advapi32's RtlGenRandom. It never ships in an FMU. */
#include <windows.h>
#define SystemFunction036 RtlGenRandomImport
#include <ntsecapi.h>
#undef SystemFunction036
BOOLEAN WINAPI SystemFunction036(PVOID, ULONG);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T len) {
  while (len > 0) {
    ULONG n = len > 0x10000000 ? 0x10000000 : (ULONG)len;
    if (!SystemFunction036(data, n)) return FALSE;
    data += n;
    len -= n;
  }
  return TRUE;
}
