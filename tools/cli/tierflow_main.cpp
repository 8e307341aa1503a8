// The `tierflow` command-line tool. Each subcommand lives in command_<name>.cpp:
//   tierflow devices
//   tierflow render SCENE.json -o OUT.png|OUT.exr [--device D] [--stats S.json] [--trace T.json]
//                   [--set key=value]...
//   tierflow view SCENE.json [--port P] [--listen ADDR] [--budget MS] [--device D]
// Exit status: 0 on success, 1 on any error (bad input, OpenCL failure), 2 on a usage error.
// Errors are one line on stderr, "tierflow: error: <message>"; output files appear complete
// or not at all.

#include <exception>
#include <new>
#include <iostream>
#include <string>
#include <vector>

#include "host/core/input_error.h"
#include "host/io/atomic_file.h"
#include "host/core/host_memory.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {
Command addDevicesCommand(CLI::App &app);
Command addRenderCommand(CLI::App &app);
Command addProjectKCommand(CLI::App &app);
Command addTetrahedralizeCommand(CLI::App &app);
Command addMumfordShahCommand(CLI::App &app);
Command addTuneCommand(CLI::App &app);
Command addBenchCommand(CLI::App &app);
Command addViewCommand(CLI::App &app);
}  // namespace tierflow::cli

namespace {

/// One line for the error itself; anything after the first line (an OpenCL build log) follows
/// verbatim, since it is what a kernel author needs.
void printError(const std::string &message) {
    size_t newline = message.find('\n');
    std::cerr << "tierflow: error: " << message.substr(0, newline) << '\n';
    if (newline != std::string::npos && newline + 1 < message.size()) {
        std::cerr << message.substr(newline + 1);
        if (message.back() != '\n') std::cerr << '\n';
    }
}

}  // namespace

int main(int argc, char **argv) {
    using namespace tierflow::cli;
    // Ctrl-C or a kill during a write leaves no "*.tmp-PID" file behind.
    tierflow::removeTemporariesOnSignals();
    CLI::App app{"tierflow: dynamically scheduled OpenCL volume rendering", "tierflow"};
    app.require_subcommand(1);
    // One line per subcommand.
    const std::vector<Command> commands = {
        addDevicesCommand(app),
        addRenderCommand(app),
        addProjectKCommand(app),
        addTetrahedralizeCommand(app),
        addMumfordShahCommand(app),
        addTuneCommand(app),
        addBenchCommand(app),
        addViewCommand(app),
    };

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError &error) {
        // --help and --version print through CLI11 and succeed; a usage error is one line in the
        // same form as every other error (CLI11's own text spans two lines and has no prefix).
        if (error.get_exit_code() == 0) return app.exit(error);
        printError(std::string(error.what()) + " (see 'tierflow --help')");
        return kExitUsage;
    }

    try {
        for (const Command &command : commands)
            if (*command.app) return command.run();
    } catch (const std::bad_alloc &) {
        // Inputs and solver sizes are checked against memory before allocating; what still runs
        // out is an allocation no check foresaw, so say which command and how much there was.
        for (const Command &command : commands)
            if (*command.app)
                printError("'tierflow " + command.app->get_name() + "' ran out of host memory (" +
                           std::to_string(tierflow::availableHostBytes() >> 20) + " MiB available)");
        return kExitError;
    } catch (const std::exception &error) {  // InputError, ClError, DeviceMemoryError, selection errors
        printError(error.what());
        return kExitError;
    } catch (...) {
        printError("unknown failure");
        return kExitError;
    }
    return kExitError;
}
