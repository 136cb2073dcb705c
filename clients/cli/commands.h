#pragma once

#include "clients/cli/args.h"
#include "clients/cpp/client.h"

namespace aloft::cli {

// Shared by the commands: defaults of a demo-sized session.
v1::SessionParams SessionParamsFromArgs(const Args& args, absl::Status* status);

// `aloft mission`: the end-to-end demo against a running aloftd.
int RunMission(client::Client& client, const Args& args);

// Prints a proto as JSON on stdout.
void PrintJson(const google::protobuf::Message& message);

}  // namespace aloft::cli
