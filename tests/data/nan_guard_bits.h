/* The bits of a double and back (by memcpy: no aliasing, no flag can assume it away), shared
 * by the NaN-guard harnesses. */
#ifndef NAN_GUARD_BITS_H
#define NAN_GUARD_BITS_H

#include <stdint.h>
#include <string.h>

static inline uint64_t bits(double x)
{
    uint64_t b;
    memcpy(&b, &x, sizeof b);
    return b;
}

static inline double from_bits(uint64_t b)
{
    double x;
    memcpy(&x, &b, sizeof x);
    return x;
}

#endif
