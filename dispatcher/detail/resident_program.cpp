#include "dispatcher/detail/resident_program.h"

#include <algorithm>
#include <cctype>

#include "dispatcher/build_options.h"
#include "dispatcher/graph.h"
#include "tierflow/cl/dispatcher_order.cl.h"
#include "tierflow/cl/dispatcher_queue.cl.h"
#include "tierflow/cl/dispatcher_resident.cl.h"
#include "tierflow/cl/queue_layout.cl.h"

namespace tierflow {

namespace {

bool isIdentifier(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

/// The source with comments blanked out (same length, so positions still match).
std::string withoutComments(std::string_view source) {
    std::string text(source);
    for (size_t i = 0; i + 1 < text.size(); ++i) {
        if (text[i] == '/' && text[i + 1] == '/') {
            while (i < text.size() && text[i] != '\n') text[i++] = ' ';
        } else if (text[i] == '/' && text[i + 1] == '*') {
            size_t end = text.find("*/", i + 2);
            end = end == std::string::npos ? text.size() : end + 2;
            std::fill(text.begin() + long(i), text.begin() + long(end), ' ');
            i = end - 1;
        }
    }
    return text;
}

std::string trimmed(std::string_view text) {
    size_t first = 0, last = text.size();
    while (first < last && std::isspace(static_cast<unsigned char>(text[first]))) ++first;
    while (last > first && std::isspace(static_cast<unsigned char>(text[last - 1]))) --last;
    return std::string(text.substr(first, last - first));
}

bool containsWord(std::string_view text, std::string_view word) {
    for (size_t at = text.find(word); at != std::string_view::npos; at = text.find(word, at + 1)) {
        const bool starts = at == 0 || !isIdentifier(text[at - 1]);
        const bool ends = at + word.size() >= text.size() || !isIdentifier(text[at + word.size()]);
        if (starts && ends) return true;
    }
    return false;
}

/// The parameter's name (its last identifier) prefixed, e.g. "__global uint *visits" ->
/// "__global uint *tf_p0_visits".
std::string renamedParameter(const std::string &parameter, const std::string &prefix) {
    size_t end = parameter.size();
    while (end > 0 && !isIdentifier(parameter[end - 1])) --end;
    size_t begin = end;
    while (begin > 0 && isIdentifier(parameter[begin - 1])) --begin;
    return parameter.substr(0, begin) + prefix + parameter.substr(begin);
}

std::string parameterName(const std::string &renamed) {
    size_t end = renamed.size();
    while (end > 0 && !isIdentifier(renamed[end - 1])) --end;
    size_t begin = end;
    while (begin > 0 && isIdentifier(renamed[begin - 1])) --begin;
    return renamed.substr(begin, end - begin);
}

}  // namespace

std::optional<std::vector<std::string>> ownKernelParameters(std::string_view source, std::string_view kernelName) {
    const std::string text = withoutComments(source);
    for (size_t at = text.find(kernelName); at != std::string::npos; at = text.find(kernelName, at + 1)) {
        const size_t end = at + kernelName.size();
        if ((at > 0 && isIdentifier(text[at - 1])) || (end < text.size() && isIdentifier(text[end]))) continue;
        size_t open = end;
        while (open < text.size() && std::isspace(static_cast<unsigned char>(text[open]))) ++open;
        if (open >= text.size() || text[open] != '(') continue;
        // The declaration's head runs back to the end of the previous declaration or statement.
        const size_t headStart = text.find_last_of(";}", at);
        const std::string_view head(text.data() + (headStart == std::string::npos ? 0 : headStart + 1),
                                    at - (headStart == std::string::npos ? 0 : headStart + 1));
        if (!(containsWord(head, "__kernel") || containsWord(head, "kernel")) || !containsWord(head, "void")) continue;
        std::vector<std::string> parameters;
        int depth = 0;
        size_t start = open + 1;
        for (size_t i = open; i < text.size(); ++i) {
            if (text[i] == '(') ++depth;
            if (text[i] == ')' && --depth == 0) {
                parameters.push_back(trimmed(std::string_view(text).substr(start, i - start)));
                break;
            }
            if (text[i] == ',' && depth == 1) {
                parameters.push_back(trimmed(std::string_view(text).substr(start, i - start)));
                start = i + 1;
            }
        }
        if (depth != 0 || parameters.empty() || parameters.front() != "TF_PROCEDURE_PARAMS") return std::nullopt;
        parameters.erase(parameters.begin());
        return parameters;
    }
    return std::nullopt;
}

ResidentProgram writeResidentProgram(const Graph &graph, const std::vector<size_t> &localSize) {
    ResidentProgram program;
    const size_t procedures = graph.size();
    if (procedures == 0 || procedures > 32) {
        program.unavailable = "the resident executor takes 1 to 32 procedures, the graph has " + std::to_string(procedures);
        return program;
    }
    bool ordered = false;
    std::vector<std::pair<std::string, std::string>> sources;  // each text once, with a procedure's name
    for (size_t p = 0; p < procedures; ++p) {
        const Procedure &procedure = graph.procedure(p);
        if (!procedure.priorityFunctionName().empty()) {
            program.unavailable = "procedure '" + procedure.name() + "' has a priority function";
            return program;
        }
        if (procedure.mapping() == PackageMapping::WorkGroupPerPackage) {
            // PoCL 3.1's LLVM 15 crashes (SIGSEGV in its loop passes) compiling a work-group
            // procedure's barriers inside the resident loop, and a crash in the driver's compiler
            // cannot be caught or probed; until that is measured to work somewhere, they run in
            // generations.
            program.unavailable = "procedure '" + procedure.name() + "' runs one work-group per package";
            return program;
        }
        if (procedure.options() != graph.procedure(0).options()) {
            program.unavailable = "procedures '" + graph.procedure(0).name() + "' and '" + procedure.name() +
                                  "' are built with different options";
            return program;
        }
        if (localSize[p] != localSize[0]) {
            program.unavailable = "procedures '" + graph.procedure(0).name() + "' and '" + procedure.name() +
                                  "' use different work-group sizes";
            return program;
        }
        ordered = ordered || procedure.staticPriority() != graph.procedure(0).staticPriority();
        if (std::none_of(sources.begin(), sources.end(), [&](const auto &known) { return known.first == procedure.source(); }))
            sources.emplace_back(procedure.source(), procedure.name());
    }
    program.localSize = localSize[0];
    program.options = BuildOptions::parse(graph.sharedDefines()).add(BuildOptions::parse(graph.procedure(0).options())).str();

    std::string signature =
        "__kernel void tf_resident(__global uchar *tf_arena0, __global uchar *tf_arena1,\n"
        "    __global volatile uint *tf_set0, __global volatile uint *tf_set1, __global volatile uint *tf_set2,\n"
        "    __global const uint *tf_layout, __global volatile uint *tf_deferred_count,\n"
        "    __global volatile uint *tf_control, __global const uint *tf_plan, const uint tf_budget";
    for (size_t p = 0; p < procedures; ++p) signature += ",\n    __global uchar *tf_deferred_" + std::to_string(p);
    std::string calls;
    cl_uint next = kResidentPrefixArguments + cl_uint(procedures);
    for (size_t p = 0; p < procedures; ++p) {
        const Procedure &procedure = graph.procedure(p);
        const auto own = ownKernelParameters(procedure.source(), procedure.kernelName());
        if (!own) {
            program.unavailable = "the parameters of kernel '" + procedure.kernelName() + "' of procedure '" +
                                  procedure.name() + "' were not found after TF_PROCEDURE_PARAMS in its source";
            return program;
        }
        for (const std::string &parameter : *own)
            if (std::all_of(parameter.begin(), parameter.end(), isIdentifier)) {
                // A macro standing for parameters: their names are not in the text.
                program.unavailable = "kernel '" + procedure.kernelName() + "' of procedure '" + procedure.name() +
                                      "' declares parameters through the macro " + parameter;
                return program;
            }
        program.firstOwnArgument.push_back(next);
        next += cl_uint(own->size());
        const std::string index = std::to_string(p);
        calls += "        if (tf_control[TF_RESIDENT_ACTION(" + index + ")] == TF_ACTION_RUN)\n            " +
                 procedure.kernelName() +
                 "((__global const uchar *)tf_in, (__global const uint *)tf_input, tf_out, tf_output, tf_layout,"
                 " tf_deferred_" + index + ", tf_deferred_count, " + index + "u, (__global uint *)tf_spare, 0u";
        for (const std::string &parameter : *own) {
            const std::string renamed = renamedParameter(parameter, "tf_p" + index + "_");
            signature += ",\n    " + renamed;
            calls += ", " + parameterName(renamed);
        }
        calls += ");\n";
    }
    const std::string P = std::to_string(procedures);
    const std::string sets = "tf_set0, tf_set1, tf_set2";
    std::string kernel = signature + ") {\n"
        "    __local uint tf_verdict;\n"
        "    if (!tf_resident_start(tf_control, &tf_verdict)) return;\n"
        "    if (get_global_id(0) == 0)\n"
        "        tf_plan_generation(tf_control, tf_set(" + sets + ", tf_control[TF_RESIDENT_IN_SET]), tf_plan, " + P +
        "u, " + (ordered ? "1u" : "0u") + ");\n"
        "    tf_grid_sync(tf_control);\n"
        "    while (tf_control[TF_RESIDENT_EXIT] == TF_EXIT_RUNNING) {\n"
        "        const uint tf_from = tf_control[TF_RESIDENT_IN_ARENA];\n"
        "        __global uchar *tf_in = tf_from ? tf_arena1 : tf_arena0;\n"
        "        __global uchar *tf_out = tf_from ? tf_arena0 : tf_arena1;\n"
        "        __global volatile uint *tf_input = tf_set(" + sets + ", tf_control[TF_RESIDENT_IN_SET]);\n"
        "        __global volatile uint *tf_output = tf_set(" + sets + ", tf_control[TF_RESIDENT_OUT_SET]);\n"
        "        __global volatile uint *tf_spare = tf_set(" + sets + ", tf_control[TF_RESIDENT_SPARE_SET]);\n"
        "        if (tf_control[TF_RESIDENT_ANY_CARRY]) {\n"
        "            for (uint p = 0; p < " + P + "u; ++p)\n"
        "                if (tf_control[TF_RESIDENT_ACTION(p)] == TF_ACTION_CARRY)\n"
        "                    tf_carry_resident(tf_in, tf_input, tf_out, tf_output, tf_layout, p);\n"
        "            tf_grid_sync(tf_control);\n"
        "        }\n" + calls +
        "        tf_grid_sync(tf_control);\n"
        "        if (get_global_id(0) == 0)\n"
        "            tf_finish_generation(tf_control, " + sets + ", tf_layout, tf_plan, " + P + "u, " +
        (ordered ? "1u" : "0u") + ", tf_budget);\n"
        "        tf_grid_sync(tf_control);\n"
        "    }\n"
        "}\n";

    program.source = std::string(cl_source::queue_layout) + "\n" + std::string(cl_source::dispatcher_queue) + "\n" +
                     std::string(cl_source::dispatcher_order) + "\n";
    for (const auto &[source, name] : sources) program.source += "#line 1 \"" + name + "\"\n" + source + "\n";
    program.source += "#line 1 \"dispatcher_resident.cl\"\n" + std::string(cl_source::dispatcher_resident) +
                      "\n#line 1 \"tf_resident\"\n" + kernel;
    return program;
}

}  // namespace tierflow
