// `tierflow view SCENE.json [--port P] [--listen ADDR] [--budget MS] [--device D] [--data DIR]`:
// explores a scene in the browser (tools/view/view_server.h). Prints the URL with its token and
// serves until interrupted.

#include <cmath>
#include <filesystem>
#include <iostream>
#include <system_error>

#include "dispatcher/executor.h"
#include "host/core/input_error.h"
#include "host/scene/device_tuning.h"
#include "tools/cli/cli_common.h"
#include "tools/view/view_server.h"

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;

struct ViewOptions {
    fs::path scene;
    int port = 8765;
    std::string listen = "127.0.0.1";
    double budget = 0.0;
    std::string device;
    fs::path data;
};

int view(const ViewOptions &options) {
    std::error_code statusError;
    if (!fs::is_regular_file(options.scene, statusError))
        throw InputError(options.scene.string() + ": scene file not found");
    if (!std::isfinite(options.budget) || options.budget < 0.0)
        throw InputError("--budget must be a number of milliseconds >= 0 (0: none)");

    ExecutorOptions executorOptions;
    std::vector<Device> devices = selectDevices(options.device);
    applyTuning(tuningFor(devices.front()), executorOptions);
    Executor executor(devices, executorOptions);

    view::ViewServerOptions serverOptions;
    serverOptions.scene = options.scene;
    serverOptions.transferFunctionFolder = resolveDataFolder(options.data) / "transfer-functions";
    serverOptions.listen = options.listen;
    serverOptions.port = options.port;
    serverOptions.budgetMilliseconds = options.budget;
    if (options.budget > 0.0)
        std::cerr << "tierflow view: preparing the budget's time-against-error curve on " << devices.front().caps.name
                  << " (kept by `tierflow tune --budget-scene`, else every quality level measured twice)" << std::endl;
    view::ViewServer server(executor, serverOptions);
    if (options.budget > 0.0) std::cerr << "tierflow view: budget curve " << server.budgetCurveSource() << std::endl;
    // The URL is the one line a script waits for (tests/view/browser_test.py), so it is flushed.
    std::cout << "tierflow view: serving " << options.scene.string() << " at " << server.url() << std::endl;
    if (options.listen != "127.0.0.1" && options.listen != "localhost" && options.listen != "::1")
        std::cerr << "tierflow view: listening on " << options.listen
                  << ", not only this machine: anyone with the URL's token can use the server\n";
    if (!server.serve()) throw InputError("--listen " + options.listen + ": the server stopped with an error");
    return 0;
}

}  // namespace

Command addViewCommand(CLI::App &app) {
    return addSubcommand<ViewOptions>(
        app, "view", "Explore a scene in the browser: a local web server with a token in its URL",
        [](CLI::App &sub, ViewOptions &options) {
            sub.add_option("scene", options.scene, "Scene file (JSON)")->required();
            sub.add_option("--port", options.port, "TCP port (0: any free one; default 8765)")
                ->check(CLI::Range(0, 65535));
            sub.add_option("--listen", options.listen,
                           "Address to listen on (default 127.0.0.1, this machine only)");
            sub.add_option("--budget", options.budget, "Frame budget in milliseconds (0: none, the default)");
            addDeviceOption(sub, options.device);
            sub.add_option("--data", options.data,
                           "Data folder whose transfer-functions/ the page offers (default TIERFLOW_DATA or the "
                           "source tree's data/)");
        },
        cli::view);
}

}  // namespace tierflow::cli
