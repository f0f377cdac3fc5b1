// ZNCC row kernel compiled for avx512 (flags set in recon/CMakeLists.txt).
#include "zncc_kernel.h"

SLTWIN_ZNCC_DEFINE(avx512, 16)
