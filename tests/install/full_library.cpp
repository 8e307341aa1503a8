// Uses the installed full library (tierflow::tierflow, whose public headers need glm): parses a
// two-point transfer function and checks its midpoint, which proves the algorithms' headers and
// library are found and link beside the dispatcher.

#include <cmath>
#include <cstdio>
#include <exception>

#include "host/core/transfer_function.h"

int main() {
    try {
        const char *json = R"([{"Name": "ramp", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0]}])";
        tierflow::TransferFunction ramp = tierflow::parseTransferFunction(json, "full_library.cpp");
        glm::dvec4 middle = ramp.evaluate(0.5);
        if (std::abs(middle.r - 0.5) > 1e-12 || std::abs(middle.a - 0.5) > 1e-12) {
            std::fprintf(stderr, "full_library: ramp(0.5) = (%g, %g, %g, %g), expected 0.5 everywhere\n", middle.r,
                         middle.g, middle.b, middle.a);
            return 1;
        }
        std::printf("full library: transfer function '%s' evaluates as expected\n", ramp.name.c_str());
        return 0;
    } catch (const std::exception &error) {
        std::fprintf(stderr, "full_library: error: %s\n", error.what());
        return 1;
    }
}
