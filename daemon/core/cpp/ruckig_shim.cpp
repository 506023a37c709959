// dgv's allocation-free C interface to the ruckig C++ core (compile-time DoF count).
//
// Everything ruckig needs lives in one `Planner<N>` object that the Rust side allocates once
// (size and alignment from dgv_ruckig{N}_storage_*) and constructs in place. The calls below
// only read and write plain double arrays: no allocation, no exceptions across the boundary.
#include <cmath>
#include <cstddef>
#include <new>

#include <ruckig/ruckig.hpp>

namespace {

template <size_t N>
struct Input {
    double current_position[N];
    double current_velocity[N];
    double current_acceleration[N];
    double target_position[N];
    double target_velocity[N];
    double target_acceleration[N];
    double max_velocity[N];
    double max_acceleration[N];
    double max_jerk[N];
    double minimum_duration;  // NaN: none
    int synchronization;      // ruckig::Synchronization
    int control_interface;    // ruckig::ControlInterface: 0 position, 1 velocity
};

template <size_t N>
struct Planner {
    ruckig::Ruckig<N> otg;
    ruckig::InputParameter<N> input;
    ruckig::OutputParameter<N> output;
    ruckig::Trajectory<N> trajectory;

    explicit Planner(double delta_time) : otg(delta_time) {}

    void load(const Input<N>& in) {
        for (size_t i = 0; i < N; ++i) {
            input.current_position[i] = in.current_position[i];
            input.current_velocity[i] = in.current_velocity[i];
            input.current_acceleration[i] = in.current_acceleration[i];
            input.target_position[i] = in.target_position[i];
            input.target_velocity[i] = in.target_velocity[i];
            input.target_acceleration[i] = in.target_acceleration[i];
            input.max_velocity[i] = in.max_velocity[i];
            input.max_acceleration[i] = in.max_acceleration[i];
            input.max_jerk[i] = in.max_jerk[i];
        }
        if (std::isnan(in.minimum_duration)) {
            input.minimum_duration.reset();
        } else {
            input.minimum_duration = in.minimum_duration;
        }
        input.synchronization = static_cast<ruckig::Synchronization>(in.synchronization);
        input.control_interface = static_cast<ruckig::ControlInterface>(in.control_interface);
    }
};

template <size_t N>
int calculate(void* storage, const Input<N>* in, double* duration) {
    try {
        auto* p = static_cast<Planner<N>*>(storage);
        p->load(*in);
        const ruckig::Result result = p->otg.calculate(p->input, p->trajectory);
        *duration = p->trajectory.get_duration();
        return static_cast<int>(result);
    } catch (...) {
        return static_cast<int>(ruckig::Result::Error);
    }
}

template <size_t N>
int update(void* storage, const Input<N>* in, double* position, double* velocity, double* acceleration) {
    try {
        auto* p = static_cast<Planner<N>*>(storage);
        p->load(*in);
        const ruckig::Result result = p->otg.update(p->input, p->output);
        for (size_t i = 0; i < N; ++i) {
            position[i] = p->output.new_position[i];
            velocity[i] = p->output.new_velocity[i];
            acceleration[i] = p->output.new_acceleration[i];
        }
        return static_cast<int>(result);
    } catch (...) {
        return static_cast<int>(ruckig::Result::Error);
    }
}

template <size_t N>
void at_time(const void* storage, double time, double* position, double* velocity, double* acceleration) {
    const auto* p = static_cast<const Planner<N>*>(storage);
    std::array<double, N> pos, vel, acc;
    p->trajectory.at_time(time, pos, vel, acc);
    for (size_t i = 0; i < N; ++i) {
        position[i] = pos[i];
        velocity[i] = vel[i];
        acceleration[i] = acc[i];
    }
}

}  // namespace

#define DGV_RUCKIG_INSTANCE(N)                                                                        \
    extern "C" size_t dgv_ruckig##N##_storage_size() { return sizeof(Planner<N>); }                   \
    extern "C" size_t dgv_ruckig##N##_storage_align() { return alignof(Planner<N>); }                 \
    extern "C" size_t dgv_ruckig##N##_input_size() { return sizeof(Input<N>); }                       \
    extern "C" int dgv_ruckig##N##_init(void* storage, double delta_time) {                           \
        try {                                                                                         \
            new (storage) Planner<N>(delta_time);                                                     \
            return 0;                                                                                 \
        } catch (...) {                                                                               \
            return -1;                                                                                \
        }                                                                                             \
    }                                                                                                 \
    extern "C" void dgv_ruckig##N##_drop(void* storage) { static_cast<Planner<N>*>(storage)->~Planner(); } \
    extern "C" int dgv_ruckig##N##_calculate(void* s, const Input<N>* in, double* duration) {        \
        return calculate<N>(s, in, duration);                                                         \
    }                                                                                                 \
    extern "C" int dgv_ruckig##N##_update(void* s, const Input<N>* in, double* p, double* v, double* a) { \
        return update<N>(s, in, p, v, a);                                                             \
    }                                                                                                 \
    extern "C" void dgv_ruckig##N##_at_time(const void* s, double t, double* p, double* v, double* a) { \
        at_time<N>(s, t, p, v, a);                                                                    \
    }

DGV_RUCKIG_INSTANCE(7)
DGV_RUCKIG_INSTANCE(14)
