// `tierflow devices`: every OpenCL device of every installed driver, one per line.

#include <iostream>

#include "dispatcher/device.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {

Command addDevicesCommand(CLI::App &app) {
    Command command;
    command.app = app.add_subcommand("devices", "List every OpenCL device, one per line");
    command.run = [] {
        std::vector<Device> devices = discoverDevices();
        if (devices.empty()) {
            std::cerr << "tierflow: error: no OpenCL device found (install an ICD such as pocl-opencl-icd, "
                         "or a GPU driver that registers one in /etc/OpenCL/vendors)\n";
            return kExitError;
        }
        for (const Device &device : devices) std::cout << describe(device) << '\n';
        return 0;
    };
    return command;
}

}  // namespace tierflow::cli
