#include "host/core/parameters.h"

#include "host/core/input_error.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

namespace tierflow {

using nlohmann::json;

namespace {

bool isIndex(const std::string &segment) {
    return !segment.empty() && segment.size() <= 9 &&
           std::all_of(segment.begin(), segment.end(), [](char c) { return c >= '0' && c <= '9'; });
}

std::string formatNumber(double value) {
    std::ostringstream text;
    text << value;
    return text.str();
}

/// A JSON value for an error message: one line, and short, since a whole object could be pasted.
/// A bare-string override is not UTF-8-checked by the JSON parser, so invalid bytes are replaced
/// rather than thrown as json::type_error (found by fuzz_scene).
std::string describe(const json &value) {
    std::string text = value.dump(-1, ' ', false, json::error_handler_t::replace);
    if (text.size() > 60) text = text.substr(0, 57) + "...";
    return text;
}

std::string join(const std::vector<std::string> &names) {
    std::string text;
    for (const std::string &name : names) text += (text.empty() ? "" : ", ") + name;
    return text;
}

}  // namespace

std::string Range::text() const {
    if (hi == std::numeric_limits<double>::infinity()) return (loOpen ? "> " : ">= ") + formatNumber(lo);
    return std::string(loOpen ? "in (" : "in [") + formatNumber(lo) + ", " + formatNumber(hi) + (hiOpen ? ")" : "]");
}

struct Parameters::Document {
    std::filesystem::path file;
    json root;
    std::map<std::string, std::string> overriddenBy;  ///< dotted key -> the override that set it
    /// Objects and arrays an override created on its way to a deeper key: the reader finding one
    /// where it expects something else means the override's key is deeper than any known key.
    std::map<std::string, std::pair<std::string, std::string>> createdBy;  ///< path -> (key, override)
    /// Objects a reader opened and, per object, the keys it asked for in the order asked.
    std::map<std::string, const json *> opened;
    std::map<std::string, std::vector<std::string>> asked;
    std::string deferredFailure;  ///< see failAfterUnknownKeys

    [[noreturn]] void fail(const std::string &what) const { throw InputError(file.string() + ": " + what); }
    const std::string *overrideOf(const std::string &key) const {
        for (std::string prefix = key;;) {
            if (auto found = overriddenBy.find(prefix); found != overriddenBy.end()) return &found->second;
            const size_t dot = prefix.rfind('.');
            if (dot == std::string::npos) return nullptr;
            prefix.resize(dot);
        }
    }
    const std::string *overrideWithin(const std::string &key) const {
        if (const std::string *above = overrideOf(key)) return above;
        const auto inside = overriddenBy.lower_bound(key + ".");
        if (inside != overriddenBy.end() && inside->first.starts_with(key + ".")) return &inside->second;
        return nullptr;
    }
    void applyOverride(const std::string &text);
};

/// Edits the document for one "key=value" override, recording which key it set.
void Parameters::Document::applyOverride(const std::string &text) {
    const auto failOverride = [&](const std::string &what) {
        throw InputError(file.string() + ": override '" + text + "': " + what);
    };
    const size_t equals = text.find('=');
    if (equals == std::string::npos) failOverride("expected key=value");
    const std::string key = text.substr(0, equals);
    const std::string valueText = text.substr(equals + 1);

    std::vector<std::string> segments;
    for (size_t start = 0;;) {
        const size_t dot = key.find('.', start);
        segments.push_back(key.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
        if (dot == std::string::npos) break;
        start = dot + 1;
    }
    for (const std::string &segment : segments)
        if (segment.empty() || segment == "#") failOverride("malformed key '" + key + "'");

    json value;
    try {
        value = json::parse(valueText);
    } catch (const json::exception &) {
        value = valueText;  // packages=rays: a bare word is meant as a string
    }

    if (!root.is_object()) failOverride("the scene is not a JSON object");
    json *node = &root;
    std::string path;
    for (size_t i = 0; i < segments.size(); ++i) {
        const std::string &segment = segments[i];
        const bool last = i + 1 == segments.size();
        json *child = nullptr;
        if (node->is_array()) {
            if (!isIndex(segment)) failOverride("unknown key '" + key + "'");
            const size_t index = std::stoul(segment);
            if (index > node->size())
                failOverride("'" + path + "' has " + std::to_string(node->size()) + " entries, so index " + segment +
                             " is out of range");
            if (index == node->size()) node->push_back(json::object());
            child = &(*node)[index];
        } else if (node->is_object()) {
            child = &(*node)[segment];
        } else {
            failOverride("'" + path + "' is not an object in the scene");
        }
        path += (path.empty() ? "" : ".") + segment;
        if (last) {
            *child = value;
            break;
        }
        // Shorthand forms become their object form so that a key inside them can be set.
        if (path == "shading" && child->is_boolean()) *child = json{{"enabled", child->get<bool>()}};
        if ((path == "volume" || path == "mesh") && child->is_string())
            *child = json{{"file", child->get<std::string>()}};
        if (child->is_null()) {
            *child = isIndex(segments[i + 1]) ? json::array() : json::object();
            createdBy.emplace(path, std::make_pair(key, text));
        }
        node = child;
    }

    // A new source replaces the old one rather than conflicting with it.
    if (key == "volume.procedural" && root["volume"].is_object()) {
        root["volume"].erase("file");
        root["volume"].erase("raw");
    } else if (key == "volume.file" && root["volume"].is_object()) {
        root["volume"].erase("procedural");
        root["volume"].erase("size");
    } else if (key == "mesh.procedural" && root["mesh"].is_object()) {
        root["mesh"].erase("file");
        root["mesh"].erase("scalar");
    } else if (key == "mesh.file" && root["mesh"].is_object()) {
        root["mesh"].erase("procedural");
        root["mesh"].erase("cells");
        root["mesh"].erase("volume_ratio");
    }
    overriddenBy[key] = text;
}

Parameters::Parameters(std::shared_ptr<Document> document, const json *node, std::string path)
    : document_(std::move(document)), node_(node), path_(std::move(path)) {
    if (node_) document_->opened.emplace(path_, node_);
    document_->asked[path_];
}

Parameters Parameters::parse(const std::string &text, const std::filesystem::path &origin,
                             const std::vector<std::string> &overrides) {
    auto document = std::make_shared<Document>();
    document->file = origin;
    try {
        document->root = json::parse(text);
    } catch (const json::exception &error) {
        throw InputError(origin.string() + ": invalid JSON: " + error.what());
    }
    for (const std::string &override : overrides) document->applyOverride(override);
    if (!document->root.is_object())
        document->fail("the scene must be a JSON object, got " + describe(document->root));
    const json *root = &document->root;
    return Parameters(std::move(document), root, "");
}

const std::filesystem::path &Parameters::file() const { return document_->file; }

std::string Parameters::dotted(const std::string &key) const {
    return path_.empty() ? key : key.empty() ? path_ : path_ + "." + key;
}

const json *Parameters::find(const std::string &key) const {
    std::vector<std::string> &asked = document_->asked[path_];
    if (std::find(asked.begin(), asked.end(), key) == asked.end()) asked.push_back(key);
    if (!node_) return nullptr;
    const auto found = node_->find(key);
    return found == node_->end() ? nullptr : &*found;
}

bool Parameters::has(const std::string &key) const { return find(key) != nullptr; }
bool Parameters::isString(const std::string &key) const {
    const json *value = find(key);
    return value && value->is_string();
}
bool Parameters::isBoolean(const std::string &key) const {
    const json *value = find(key);
    return value && value->is_boolean();
}
bool Parameters::isObject(const std::string &key) const {
    const json *value = find(key);
    return value && value->is_object();
}

void Parameters::fail(const std::string &what) const { document_->fail(what); }

void Parameters::failAfterUnknownKeys(const std::string &what) const {
    if (document_->deferredFailure.empty()) document_->deferredFailure = what;
}

void Parameters::failValue(const std::string &key, const std::string &expected) const {
    const std::string where = dotted(key);
    if (const auto created = document_->createdBy.find(where); created != document_->createdBy.end())
        throw InputError(file().string() + ": override '" + created->second.second + "': unknown key '" +
                         created->second.first + "'");
    const json *value = find(key);
    fail("'" + where + "' must be " + expected + ", got " + (value ? describe(*value) : "nothing") +
         overrideNote(key));
}

std::string Parameters::overrideNote(const std::string &key) const {
    const std::string *text = document_->overrideOf(dotted(key));
    return text ? " (set by override '" + *text + "')" : std::string();
}

std::string Parameters::overrideNoteWithin(const std::string &key) const {
    const std::string *text = document_->overrideWithin(dotted(key));
    return text ? " (set by override '" + *text + "')" : std::string();
}

bool Parameters::overriddenWithin(const std::string &key) const {
    return document_->overrideWithin(dotted(key)) != nullptr;
}

double Parameters::number(const std::string &key, double fallback, Range range) const {
    const json *value = find(key);
    if (!value) return fallback;
    // JSON has no NaN, but an override like "step=1e999" parses to infinity.
    if (!value->is_number() || !std::isfinite(value->get<double>()) || !range.contains(value->get<double>()))
        failValue(key, "a number " + range.text());
    return value->get<double>();
}

int Parameters::integer(const std::string &key, int fallback, int lo, int hi) const {
    const json *value = find(key);
    if (!value) return fallback;
    const std::string expected = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    if (!value->is_number()) failValue(key, expected);
    const double number = value->get<double>();
    if (!std::isfinite(number) || number != std::floor(number) || number < lo || number > hi)
        failValue(key, expected);
    return int(number);
}

uint64_t Parameters::count(const std::string &key, uint64_t fallback, const std::string &expected) const {
    const json *value = find(key);
    if (!value) return fallback;
    // 2^53: the largest integer a JSON number (a double) holds exactly.
    if (!value->is_number() || !std::isfinite(value->get<double>()) || value->get<double>() < 0.0 ||
        value->get<double>() != std::floor(value->get<double>()) || value->get<double>() > 9007199254740992.0)
        failValue(key, expected);
    return value->is_number_unsigned() ? value->get<uint64_t>() : uint64_t(value->get<double>());
}

bool Parameters::boolean(const std::string &key, bool fallback) const {
    const json *value = find(key);
    if (!value) return fallback;
    if (!value->is_boolean()) failValue(key, "true or false");
    return value->get<bool>();
}

std::string Parameters::string(const std::string &key, const std::string &fallback) const {
    const json *value = find(key);
    if (!value) return fallback;
    if (!value->is_string()) failValue(key, "a string");
    return value->get<std::string>();
}

size_t Parameters::choiceIndex(const std::string &key, const std::vector<std::string> &names) const {
    const std::string name = string(key, "");
    for (size_t i = 0; i < names.size(); ++i)
        if (names[i] == name) return i;
    std::string expected;
    for (size_t i = 0; i < names.size(); ++i)
        expected += std::string(i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + "\"" + names[i] + "\"";
    failValue(key, expected);
}

std::vector<double> Parameters::numbers(const std::string &key, size_t size, Range range,
                                        const std::string &expected) const {
    const json *value = find(key);
    if (!value || !value->is_array() || value->size() != size) failValue(key, expected);
    std::vector<double> result;
    for (const json &component : *value) {
        if (!component.is_number() || !std::isfinite(component.get<double>()) ||
            !range.contains(component.get<double>()))
            failValue(key, expected);
        result.push_back(component.get<double>());
    }
    return result;
}

glm::dvec3 Parameters::vector3(const std::string &key, glm::dvec3 fallback, Range range) const {
    if (!has(key)) return fallback;
    const bool unbounded = range.lo == -std::numeric_limits<double>::infinity();
    const std::vector<double> v =
        numbers(key, 3, range, unbounded ? "an array of 3 finite numbers" : "an array of 3 numbers " + range.text());
    return {v[0], v[1], v[2]};
}

std::vector<int> Parameters::integers(const std::string &key, size_t size, int lo, int hi,
                                      const std::string &shape) const {
    const json *value = find(key);
    if (!value || !value->is_array() || value->size() != size) failValue(key, shape);
    const std::string expected = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    std::vector<int> result;
    for (const json &component : *value) {
        const double number = component.is_number() ? component.get<double>() : NAN;
        if (!std::isfinite(number) || number != std::floor(number) || number < lo || number > hi)
            fail("'" + dotted(key) + "' must be " + expected + ", got " + describe(component) + overrideNote(key));
        result.push_back(int(number));
    }
    return result;
}

std::filesystem::path Parameters::path(const std::string &key) const {
    if (!has(key)) {
        failAfterUnknownKeys("missing required key '" + dotted(key) + "'");
        return {};
    }
    const std::string text = string(key, "");
    if (text.empty()) failValue(key, "a non-empty path");
    return resolvePath(text, dotted(key));
}

std::filesystem::path Parameters::resolvePath(const std::string &text, const std::string &dottedKey) const {
    std::filesystem::path path(text);
    if (path.is_relative()) {
        // A path typed on the command line means what it means in the shell's directory.
        const std::filesystem::path base = document_->overrideOf(dottedKey)
                                               ? std::filesystem::current_path()
                                               : std::filesystem::absolute(file()).parent_path();
        path = base / path;
    }
    return path.lexically_normal();
}

std::vector<std::filesystem::path> Parameters::paths(const std::string &key, const std::string &expected) const {
    const json *value = find(key);
    if (!value) {
        failAfterUnknownKeys("missing required key '" + dotted(key) + "'");
        return {};
    }
    if (!value->is_array() || value->empty()) failValue(key, expected);
    std::vector<std::filesystem::path> entries;
    for (size_t i = 0; i < value->size(); ++i) {
        const std::string entry = key + "." + std::to_string(i);
        if (!(*value)[i].is_string() || (*value)[i].get<std::string>().empty())
            fail("'" + dotted(entry) + "' must be a non-empty path, got " + describe((*value)[i]) + overrideNote(entry));
        entries.push_back(resolvePath((*value)[i].get<std::string>(), dotted(entry)));
    }
    return entries;
}

Parameters Parameters::object(const std::string &key) const {
    const json *value = find(key);
    if (value && !value->is_object()) failValue(key, "an object");
    return Parameters(document_, value, dotted(key));
}

std::vector<Parameters> Parameters::objects(const std::string &key, const std::string &expected) const {
    const json *value = find(key);
    std::vector<Parameters> entries;
    if (!value) return entries;
    if (!value->is_array()) failValue(key, expected);
    for (size_t i = 0; i < value->size(); ++i) {
        const std::string entry = dotted(key) + "." + std::to_string(i);
        if (!(*value)[i].is_object())
            fail("'" + entry + "' must be an object, got " + describe((*value)[i]) +
                 overrideNote(key + "." + std::to_string(i)));
        entries.push_back(Parameters(document_, &(*value)[i], entry));
    }
    return entries;
}

std::string Parameters::canonicalText(const std::set<std::string> &leftOut) const {
    json copy = document_->root;  // nlohmann::json keeps object keys sorted
    if (copy.is_object())
        for (const std::string &key : leftOut) copy.erase(key);
    return copy.dump();
}

std::set<std::string> Parameters::givenKeys() const {
    std::set<std::string> keys;
    const auto collect = [&keys](const auto &self, const json &value, const std::string &path) -> void {
        if (!value.is_object()) return;
        for (const auto &[key, child] : value.items()) {
            const std::string dotted = path.empty() ? key : path + "." + key;
            keys.insert(dotted);
            self(self, child, dotted);
        }
    };
    collect(collect, document_->root, "");
    return keys;
}

void Parameters::reportUnused() const {
    for (const auto &[path, node] : document_->opened) {
        const std::vector<std::string> &asked = document_->asked[path];
        for (const auto &[key, value] : node->items()) {
            if (std::find(asked.begin(), asked.end(), key) != asked.end()) continue;
            const std::string where = path.empty() ? key : path + "." + key;
            if (const auto set = document_->overriddenBy.find(where); set != document_->overriddenBy.end())
                throw InputError(file().string() + ": override '" + set->second + "': unknown key '" + where + "'");
            std::vector<std::string> known;
            for (const std::string &name : asked)
                if (name != "$comment") known.push_back(name);
            const std::string *above = document_->overrideOf(path);
            fail("unknown key '" + where + "'" + (above ? " (set by override '" + *above + "')" : std::string()) +
                 " (known: " + join(known) + ")");
        }
    }
    if (!document_->deferredFailure.empty()) fail(document_->deferredFailure);
}

}  // namespace tierflow
