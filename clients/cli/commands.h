#pragma once

#include "clients/cli/args.h"
#include "clients/cpp/client.h"

namespace aloft::cli {

// Shared by the commands: defaults of a demo-sized session.
v1::SessionParams SessionParamsFromArgs(const Args& args, absl::Status* status);

// `aloft mission`: the end-to-end demo against a running aloftd.
int RunMission(client::Client& client, const Args& args);

// `aloft fly`: a closed-loop flight (simulator + bridge in-process) against
// the server; 0 when the goal was reached without a collision.
int RunFly(const Args& args, int (*fail)(const absl::Status&));

// The points of an "x y z"-per-line file (a taught path).
absl::StatusOr<std::vector<Vec3>> ReadPathFile(const std::string& path);

// Prints a proto as JSON on stdout.
void PrintJson(const google::protobuf::Message& message);

}  // namespace aloft::cli
