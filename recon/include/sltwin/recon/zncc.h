// Fast full-search ZNCC engine with runtime instruction-set dispatch. It returns the same
// MatchResult as the scalar reference (recon.h, match_reference), which tests hold it equal to.
#pragma once
#include <string>

#include "sltwin/recon/recon.h"

namespace sltwin::recon {

enum class Isa { Portable, Avx2, Avx512 };

const char* isa_name(Isa isa);
// Parses "auto", "avx512", "avx2" or "portable"; "auto" picks the best the CPU supports.
Isa parse_isa(const std::string& name);
bool isa_supported(Isa isa);
Isa best_isa();

MatchResult match_fast(const NormalizedStack& L, const NormalizedStack& R, int d_min, int d_max,
                       const ReconOptions& opt, Isa isa);

// Peak FMA throughput (GFLOP/s) of `threads` threads on this ISA, from a register-resident
// loop run for about `seconds`.
double measure_peak_gflops(Isa isa, int threads, double seconds = 0.3);

}  // namespace sltwin::recon
