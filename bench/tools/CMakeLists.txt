# LD_PRELOAD allocation counter for whole-process measurements (scripts/resource_bench.sh).
add_library(rigdrive_malloc_count SHARED malloc_count.cpp)
target_compile_options(rigdrive_malloc_count PRIVATE -fno-builtin)
