// ncs-bridge: the QBot 2e (Kobuki base) in the loop, in place of ncs-plant for loops with
// `plant_process: bridge` (see bridge/README.md, "The bridge process").
//
// Hardware-in-the-loop split of the paper's Section V (docs/paper/errata.md): the velocity dynamics (65)
// are integrated here on the wall clock with the latest applied input (ncs/<loop>/input); the
// base is commanded that virtual velocity (radius 0, straight), limited by bridge.max_speed and
// bridge.max_accel, after each feedback packet (50 Hz); the position comes from the wheel
// odometry. Published on ncs/<loop>/state at the loop period: x = [x_odometry, v_virtual],
// pose = odometry (x, y, heading) in the frame of the pose at start.
//
// Safety: zero speed on watchdog (no fresh input within bridge.watchdog), on feedback silence,
// on a bumper / wheel-drop / cliff event (the run fails), on a serial error or hang-up (the run
// fails), on SIGINT/SIGTERM, after clock.duration, in finish() and in the destructor.
#pragma once

#include <memory>

#include "common/dds_process.hpp"

namespace ncs {

// nullptr for loops served by ncs-plant. Throws std::invalid_argument (naming the field) for a
// lockstep clock or an unsupported bridge.position_source, and a std::runtime_error naming
// bridge.device / bridge.connect_timeout when the base cannot be opened or does not answer.
std::unique_ptr<Node> make_bridge_node(ProcessContext& ctx, const LoopConfig& loop);

}  // namespace ncs
