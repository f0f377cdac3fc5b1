#!/bin/sh
# Fails if the given object files define any weak or unique global symbol (nm types W, V, u).
# Such symbols (inline functions, template instances) may be merged by the linker across
# translation units compiled for different instruction sets.
weak=$(nm -C --defined-only "$@" | grep -E '^[0-9a-f]+ [WVu] ')
if [ -n "$weak" ]; then
  echo "weak symbols in ISA-specific objects:"
  echo "$weak"
  exit 1
fi
echo "no weak symbols in $# objects"
