// ZNCC row kernel compiled for avx2 (flags set in recon/CMakeLists.txt).
#include "zncc_kernel.h"

SLTWIN_ZNCC_DEFINE(avx2, 8)
