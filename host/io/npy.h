#pragma once
// NumPy .npy arrays (format versions 1.0 to 3.0): float32 or float64, either byte order, C order.
// That is all project-k needs; anything else (another dtype, Fortran order, a header that lies
// about the data size) is an InputError naming the file.

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "host/io/atomic_file.h"

namespace tierflow {

enum class NpyType { Float32, Float64 };

struct NpyArray {
    std::vector<size_t> shape;
    std::vector<double> values;  ///< C order
    NpyType type = NpyType::Float64;
    size_t size() const;  ///< product of the shape (1 for a scalar)
};

/// Reads a float32/float64 C-order array. Rejects bad magic, an unsupported version, dtype or
/// order, a malformed header, truncated or trailing data, and (unless `allowNonFinite`) NaN or
/// infinite values.
NpyArray readNpy(const std::filesystem::path &file, bool allowNonFinite = false);
/// Writes format 1.0 (little-endian, C order), through a temporary file renamed into place (with
/// a batch, by batch->commit()).
void writeNpy(const std::filesystem::path &file, const std::vector<size_t> &shape, const std::vector<double> &values,
              NpyType type, OutputBatch *batch = nullptr);

}  // namespace tierflow
