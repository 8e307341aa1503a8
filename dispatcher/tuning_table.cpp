#include "dispatcher/tuning_table.h"

#include <unistd.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>
#include <system_error>

namespace tierflow {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string lowercase(std::string text) {
    std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return text;
}

bool contains(const std::string &haystack, const std::string &lowerNeedle) {
    return lowerNeedle.empty() || lowercase(haystack).find(lowerNeedle) != std::string::npos;
}

std::optional<DeviceType> parseDeviceType(const std::string &text) {
    if (text == "gpu") return DeviceType::Gpu;
    if (text == "cpu") return DeviceType::Cpu;
    if (text == "accelerator") return DeviceType::Accelerator;
    if (text == "other") return DeviceType::Other;
    return std::nullopt;
}

std::string readWholeFile(const fs::path &file) {
    std::ifstream stream(file, std::ios::binary);
    if (!stream) throw TuningError(file.string() + ": cannot read tuning table");
    std::ostringstream text;
    text << stream.rdbuf();
    return text.str();
}

json entryToJson(const TuningTable::Entry &entry) {
    json out = json::object();
    switch (entry.kind) {
    case TuningTable::Entry::Kind::Default: out["default"] = true; break;
    case TuningTable::Entry::Kind::Device: out["device"] = entry.device; break;
    case TuningTable::Entry::Kind::Pattern: {
        json match = json::object();
        if (entry.match.type) match["type"] = std::string(to_string(*entry.match.type));
        if (!entry.match.vendor.empty()) match["vendor"] = entry.match.vendor;
        if (!entry.match.name.empty()) match["name"] = entry.match.name;
        if (!entry.match.platform.empty()) match["platform"] = entry.match.platform;
        out["match"] = match;
        break;
    }
    }
    out["values"] = json(entry.values);
    return out;
}

}  // namespace

std::vector<TuningKey> dispatcherTuningKeys() {
    return {{tuning_keys::kPipelineDepth, 4, 1, 64,
             "generations kept enqueued ahead of the count readback (ExecutorOptions::pipelineDepth)"}};
}

std::string to_string(TuningSource source) {
    switch (source) {
    case TuningSource::BuiltIn: return "built-in";
    case TuningSource::DefaultEntry: return "default entry";
    case TuningSource::PatternEntry: return "pattern entry";
    case TuningSource::DeviceEntry: return "device entry";
    }
    return "?";
}

int64_t DeviceTuning::get(const std::string &key) const {
    auto found = values.find(key);
    if (found == values.end()) throw std::out_of_range("tuning key '" + key + "' is not registered");
    return found->second.value;
}

TuningSource DeviceTuning::source(const std::string &key) const {
    auto found = values.find(key);
    if (found == values.end()) throw std::out_of_range("tuning key '" + key + "' is not registered");
    return found->second.source;
}

int TuningTable::Match::conditions() const {
    return int(type.has_value()) + int(!vendor.empty()) + int(!name.empty()) + int(!platform.empty());
}

bool TuningTable::Match::matches(const DeviceCapabilities &caps) const {
    return (!type || *type == caps.type) && contains(caps.vendor, vendor) && contains(caps.name, name) &&
           contains(caps.platformName, platform);
}

TuningTable::TuningTable(std::vector<TuningKey> keys) : keys_(std::move(keys)) {}

const TuningKey *TuningTable::key(const std::string &name) const {
    for (const TuningKey &candidate : keys_)
        if (candidate.name == name) return &candidate;
    return nullptr;
}

void TuningTable::validate(const Entry &entry, const std::string &where) const {
    for (const auto &[name, value] : entry.values) {
        const TuningKey *known = key(name);
        if (!known) throw TuningError(where + ": unknown tuning key '" + name + "'");
        if (value < known->minimum || value > known->maximum)
            throw TuningError(where + ": " + name + " = " + std::to_string(value) + " is outside [" +
                              std::to_string(known->minimum) + ", " + std::to_string(known->maximum) + "]");
    }
}

std::vector<TuningTable::Entry> TuningTable::parseFile(const fs::path &file) const {
    const std::string name = file.string();
    json document;
    try {
        document = json::parse(readWholeFile(file));
    } catch (const json::parse_error &error) {
        throw TuningError(name + ": invalid JSON at byte " + std::to_string(error.byte));
    } catch (const json::exception &error) {
        // A number beyond a double's range is out_of_range (406), not a parse error.
        throw TuningError(name + ": invalid JSON: " + std::string(error.what()).substr(0, 120));
    }
    if (!document.is_object()) throw TuningError(name + ": expected an object with \"entries\"");
    for (const auto &[key, value] : document.items())
        if (key != "entries" && key != "$comment") throw TuningError(name + ": unknown key '" + key + "'");
    if (!document.contains("entries") || !document["entries"].is_array())
        throw TuningError(name + ": \"entries\" must be a list");

    std::vector<Entry> entries;
    for (size_t index = 0; index < document["entries"].size(); ++index) {
        const json &item = document["entries"][index];
        const std::string where = name + ": entries." + std::to_string(index);
        if (!item.is_object()) throw TuningError(where + " must be an object");
        Entry entry;
        entry.file = name;
        int selectors = 0;
        for (const auto &[key, value] : item.items()) {
            if (key == "$comment") continue;
            if (key == "default") {
                if (!value.is_boolean() || !value.get<bool>()) throw TuningError(where + ".default must be true");
                entry.kind = Entry::Kind::Default;
                ++selectors;
            } else if (key == "device") {
                if (!value.is_string() || value.get<std::string>().empty())
                    throw TuningError(where + ".device must be a non-empty device name");
                entry.kind = Entry::Kind::Device;
                entry.device = value.get<std::string>();
                ++selectors;
            } else if (key == "match") {
                if (!value.is_object() || value.empty())
                    throw TuningError(where + ".match must be a non-empty object");
                entry.kind = Entry::Kind::Pattern;
                for (const auto &[condition, text] : value.items()) {
                    if (!text.is_string()) throw TuningError(where + ".match." + condition + " must be a string");
                    std::string lower = lowercase(text.get<std::string>());
                    if (condition == "type") {
                        entry.match.type = parseDeviceType(lower);
                        if (!entry.match.type)
                            throw TuningError(where + ".match.type: expected gpu, cpu, accelerator or other");
                    } else if (condition == "vendor") {
                        entry.match.vendor = lower;
                    } else if (condition == "name") {
                        entry.match.name = lower;
                    } else if (condition == "platform") {
                        entry.match.platform = lower;
                    } else {
                        throw TuningError(where + ".match: unknown key '" + condition + "'");
                    }
                }
                ++selectors;
            } else if (key == "values") {
                if (!value.is_object()) throw TuningError(where + ".values must be an object");
                for (const auto &[valueName, number] : value.items()) {
                    if (!number.is_number_integer())
                        throw TuningError(where + ".values." + valueName + " must be an integer");
                    entry.values[valueName] = number.get<int64_t>();
                }
            } else {
                throw TuningError(where + ": unknown key '" + key + "'");
            }
        }
        if (selectors != 1) throw TuningError(where + ": needs exactly one of \"default\", \"match\", \"device\"");
        validate(entry, where + ".values");
        entries.push_back(std::move(entry));
    }
    return entries;
}

void TuningTable::loadFile(const fs::path &file) {
    std::vector<Entry> entries = parseFile(file);
    for (Entry &entry : entries) entries_.push_back(std::move(entry));
}

void TuningTable::load(const fs::path &fileOrFolder) {
    std::error_code error;
    if (fs::is_directory(fileOrFolder, error)) {
        std::vector<fs::path> files;
        for (const fs::directory_entry &item : fs::directory_iterator(fileOrFolder, error))
            if (item.path().extension() == ".json") files.push_back(item.path());
        if (error) throw TuningError(fileOrFolder.string() + ": cannot list tuning tables: " + error.message());
        std::sort(files.begin(), files.end());
        for (const fs::path &file : files) loadFile(file);
    } else if (fs::exists(fileOrFolder, error)) {
        loadFile(fileOrFolder);
    } else {
        throw TuningError(fileOrFolder.string() + ": tuning table not found");
    }
}

void TuningTable::add(Entry entry) {
    validate(entry, entry.file.empty() ? std::string("tuning entry") : entry.file);
    entries_.push_back(std::move(entry));
}

DeviceTuning TuningTable::lookup(const DeviceCapabilities &caps) const {
    DeviceTuning tuning;
    tuning.device = caps.name;
    for (const TuningKey &known : keys_) tuning.values[known.name] = {known.defaultValue, TuningSource::BuiltIn, {}};

    // Later files override earlier ones at the same level; among patterns, more conditions win.
    auto apply = [&](const Entry &entry, TuningSource source) {
        for (const auto &[name, value] : entry.values) tuning.values[name] = {value, source, entry.file};
    };
    for (const Entry &entry : entries_)
        if (entry.kind == Entry::Kind::Default) apply(entry, TuningSource::DefaultEntry);
    std::vector<const Entry *> patterns;
    for (const Entry &entry : entries_)
        if (entry.kind == Entry::Kind::Pattern && entry.match.matches(caps)) patterns.push_back(&entry);
    std::stable_sort(patterns.begin(), patterns.end(), [](const Entry *a, const Entry *b) {
        return a->match.conditions() < b->match.conditions();
    });
    for (const Entry *entry : patterns) apply(*entry, TuningSource::PatternEntry);
    for (const Entry &entry : entries_)
        if (entry.kind == Entry::Kind::Device && entry.device == caps.name) apply(entry, TuningSource::DeviceEntry);
    return tuning;
}

void TuningTable::writeDeviceEntry(const fs::path &file, const std::string &deviceName,
                                   const std::map<std::string, int64_t> &values) const {
    std::vector<Entry> entries;
    std::error_code error;
    if (fs::exists(file, error)) entries = parseFile(file);
    Entry *target = nullptr;
    for (Entry &entry : entries)
        if (entry.kind == Entry::Kind::Device && entry.device == deviceName) target = &entry;
    if (!target) {
        Entry fresh;
        fresh.kind = Entry::Kind::Device;
        fresh.device = deviceName;
        entries.push_back(fresh);
        target = &entries.back();
    }
    for (const auto &[name, value] : values) target->values[name] = value;
    validate(*target, file.string());

    json document = {{"$comment", "tierflow per-device tuning table (written by `tierflow tune`; see "
                                  "dispatcher/tuning_table.h)"},
                     {"entries", json::array()}};
    for (const Entry &entry : entries) document["entries"].push_back(entryToJson(entry));

    fs::path temporary = file;
    temporary += ".tmp-" + std::to_string(::getpid());
    {
        std::ofstream stream(temporary, std::ios::binary | std::ios::trunc);
        if (stream) stream << document.dump(2) << '\n';
        if (stream) stream.flush();
        if (!stream) {
            fs::remove(temporary, error);
            throw TuningError(file.string() + ": cannot write tuning table");
        }
    }
    fs::rename(temporary, file, error);
    if (error) {
        std::error_code ignored;
        fs::remove(temporary, ignored);
        throw TuningError(file.string() + ": cannot write tuning table: " + error.message());
    }
}

}  // namespace tierflow
