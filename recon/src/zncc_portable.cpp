// ZNCC row kernel compiled for portable (flags set in recon/CMakeLists.txt).
#include "zncc_kernel.h"

SLTWIN_ZNCC_DEFINE(portable, 4)
