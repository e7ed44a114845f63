/* The long variant of test_stress.c (ctest label "long", left out of
 * tests/run): the same adversarial texels, 10M of them, or
 * $BTF_STRESS_TEXELS. */
#define BTF_STRESS_DEFAULT_COUNT 10000000
#include "test_stress.c"
