/* test.h - a minimal check framework for the host-native tests. */
#ifndef LFR_TEST_H
#define LFR_TEST_H

#include <stdio.h>

extern int test_failures;
extern int test_checks;

#define CHECK(cond)                                                                        \
    do {                                                                                   \
        test_checks++;                                                                     \
        if (!(cond)) {                                                                     \
            test_failures++;                                                               \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);       \
        }                                                                                  \
    } while (0)

#define CHECK_EQ(a, b)                                                                     \
    do {                                                                                   \
        long long a_ = (long long)(a), b_ = (long long)(b);                                \
        test_checks++;                                                                     \
        if (a_ != b_) {                                                                    \
            test_failures++;                                                               \
            fprintf(stderr, "%s:%d: CHECK_EQ failed: %s == %lld, %s == %lld\n", __FILE__,  \
                    __LINE__, #a, a_, #b, b_);                                             \
        }                                                                                  \
    } while (0)

void test_protocol(void);
void test_command(void);
void test_control(void);

#endif
