/* test_main.c - runs every host-native test group; exit status 0 only if all checks pass. */
#include "test.h"

int test_failures;
int test_checks;

int main(void)
{
    test_protocol();
    test_command();
    test_control();
    printf("host-native tests: %d checks, %d failures\n", test_checks, test_failures);
    return test_failures ? 1 : 0;
}
