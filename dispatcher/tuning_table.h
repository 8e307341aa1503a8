#pragma once
// Per-device tuning parameters (the CLBlast pattern): a table of entries, each holding integer
// values by key, looked up by the device a run uses. The dispatcher knows nothing of rendering,
// so keys are plain strings ("illumination.pixels_per_package"); whoever owns a parameter
// registers it with its built-in default and range (host/scene/device_tuning.h for the algorithms).
//
// Table files are JSON:
//
//   {"$comment": "...",
//    "entries": [
//      {"default": true, "values": {"dispatcher.pipeline_depth": 4}},
//      {"match": {"type": "gpu", "vendor": "nvidia"}, "values": {...}},
//      {"device": "NVIDIA H100 80GB HBM3", "values": {...}}]}
//
// Lookup, per key: the entry whose "device" equals the device name exactly; else the matching
// "match" entry with the most conditions (type: gpu|cpu|accelerator|other; vendor, name and
// platform: case-insensitive substrings); else the "default" entry; else the registered default.
// Entries may give only some keys, so a device entry overrides just what was tuned for it.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dispatcher/device.h"

namespace tierflow {

/// A malformed table file, an unknown key or a value out of range; the message is one line
/// that starts with the file name.
class TuningError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

struct TuningKey {
    std::string name;
    int64_t defaultValue = 0;
    int64_t minimum = 1, maximum = INT64_MAX;
    std::string description;
};

/// The tuning keys of the dispatcher itself.
namespace tuning_keys {
inline constexpr const char *kPipelineDepth = "dispatcher.pipeline_depth";
}
std::vector<TuningKey> dispatcherTuningKeys();

/// Where a looked-up value came from.
enum class TuningSource { BuiltIn, DefaultEntry, PatternEntry, DeviceEntry };
std::string to_string(TuningSource source);

/// The resolved values for one device, every registered key present.
struct DeviceTuning {
    struct Value {
        int64_t value = 0;
        TuningSource source = TuningSource::BuiltIn;
        std::string file;  ///< the table file it came from (empty for built-in)
    };
    std::string device;
    std::map<std::string, Value> values;

    /// The value of a registered key; std::out_of_range naming the key otherwise.
    int64_t get(const std::string &key) const;
    int getInt(const std::string &key) const { return int(get(key)); }
    TuningSource source(const std::string &key) const;
};

class TuningTable {
  public:
    struct Match {
        std::optional<DeviceType> type;
        std::string vendor, name, platform;  ///< lower-case substrings; empty: any
        int conditions() const;
        bool matches(const DeviceCapabilities &caps) const;
    };
    struct Entry {
        enum class Kind { Default, Pattern, Device } kind = Kind::Default;
        std::string device;  ///< Device: the exact name
        Match match;         ///< Pattern
        std::map<std::string, int64_t> values;
        std::string file;
    };

    explicit TuningTable(std::vector<TuningKey> keys);

    /// Adds the entries of one table file; TuningError naming the file on any problem, before
    /// anything of that file is added.
    void loadFile(const std::filesystem::path &file);
    /// A file, or a folder whose *.json files are loaded in name order.
    void load(const std::filesystem::path &fileOrFolder);
    /// Adds an entry (as a file would); validates keys and ranges.
    void add(Entry entry);

    DeviceTuning lookup(const DeviceCapabilities &caps) const;
    const std::vector<TuningKey> &keys() const { return keys_; }
    const TuningKey *key(const std::string &name) const;
    const std::vector<Entry> &entries() const { return entries_; }

    /// Sets the device entry of `deviceName` in `file` to `values` (merged over what that entry
    /// held), keeping the file's other entries; creates the file when absent. Written to a
    /// temporary name and renamed. TuningError naming the file when it cannot be read or written.
    void writeDeviceEntry(const std::filesystem::path &file, const std::string &deviceName,
                          const std::map<std::string, int64_t> &values) const;

  private:
    std::vector<Entry> parseFile(const std::filesystem::path &file) const;
    void validate(const Entry &entry, const std::string &where) const;

    std::vector<TuningKey> keys_;
    std::vector<Entry> entries_;
};

}  // namespace tierflow
