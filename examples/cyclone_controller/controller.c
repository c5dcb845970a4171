/* An external controller for the NCS emulator in C with Eclipse Cyclone DDS (docs/EXTERNAL.md).
 *
 * It replaces ncs-controller in a loop whose scenario says loops.<loop>.controller.external: true:
 * subscribes to ncs/<loop>/measurement_q (QuantizedSignal), runs the quantized adaptive
 * backstepping law of the paper (19)-(25) exactly as the C++ controller does
 * (controller/backstepping.cpp, controller/controller_unit.cpp: explicit Euler step of the
 * projected update law, radial map back into the ball), and publishes ncs/<loop>/command
 * (Command) and ncs/<loop>/telemetry (Telemetry; optional for an external unit: --no-telemetry
 * publishes the command alone, what a controller must do). The plant model is the QBot of Section V:
 * psi = 0, phi = -x2^2 (--damping v2) or -x2|x2| (--damping v-abs-v); n = 2 .. 32 integrator
 * chain (gains c_1..c_n), one unknown parameter.
 *
 *   ncs-example-cyclone-controller --domain N --loop qbot [--realtime --period 0.01]
 *       [--c 1.5,0.9] [--gamma 0.1] [--L-theta 0.2] [--theta-hat0 0] [--setpoint 1]
 *       [--damping v2] [--deadline S] [--lease 2] [--count K] [--ros2-names] [--no-telemetry]
 *       [--readers N]
 *
 * Before it handles the first sample it waits (up to 20 s) until its command writer matched N
 * readers (default 2: the downlink and the recorder) and its telemetry writer N - 1: the
 * emulator sees this program's writers from its readers' side only, and a sample published
 * before the writer matched a reader is not that reader's (VOLATILE), so the recorder would miss
 * the first commands of a fast lockstep run (docs/EXTERNAL.md).
 *
 * Loopback only by default: without CYCLONEDDS_URI the domain is configured for 127.0.0.1
 * (no multicast, unicast discovery of participant indices 0..119 on 127.0.0.1), the same as the
 * emulator's `loopback` transport. With CYCLONEDDS_URI set, that configuration is used instead.
 * Stops on SIGINT / SIGTERM (exit 0), or after --count samples.
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dds/dds.h"
#include "ncs.h"
#include "loopback.h"
#include "section5_law.h"

static volatile sig_atomic_t stop = 0;
static void on_signal(int s) {
  (void)s;
  stop = 1;
}

static long long monotonic_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int parse_list(const char* s, double* out, int max) {
  int n = 0;
  char* end;
  while (*s && n < max) {
    out[n++] = strtod(s, &end);
    if (end == s) return -1;
    s = end;
    if (*s == ',') ++s;
  }
  return *s ? -1 : n;
}

static void usage(const char* argv0) {
  fprintf(stderr,
          "usage: %s --domain N --loop NAME [--realtime] [--period T] [--c c1,c2,...] [--gamma G]\n"
          "          [--L-theta L] [--theta-hat0 TH] [--setpoint XS] [--damping v2|v-abs-v]\n"
          "          [--deadline S] [--lease S] [--count K] [--ros2-names] [--no-telemetry] [--readers N]\n",
          argv0);
}

int main(int argc, char** argv) {
  struct ncs_law w;
  memset(&w, 0, sizeof w);
  int domain = -1, realtime = 0, ros2 = 0, telemetry = 1, readers = 2;
  const char* loop = NULL;
  double period = 0.01, deadline = -1.0, lease = 2.0;
  long long count = -1;
  w.n = 2;
  w.c[0] = 1.5;
  w.c[1] = 0.9;
  w.gamma = 0.1;
  w.L = 0.2;
  w.theta_hat = 0.0;
  w.setpoint = 1.0;
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    const char* v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--realtime")) {
      realtime = 1;
      continue;
    }
    if (!strcmp(a, "--ros2-names")) {
      ros2 = 1;
      continue;
    }
    if (!strcmp(a, "--no-telemetry")) {
      telemetry = 0;
      continue;
    }
    if (!v) {
      usage(argv[0]);
      return 2;
    }
    ++i;
    if (!strcmp(a, "--domain"))
      domain = atoi(v);
    else if (!strcmp(a, "--loop"))
      loop = v;
    else if (!strcmp(a, "--period"))
      period = atof(v);
    else if (!strcmp(a, "--c")) {
      w.n = parse_list(v, w.c, MAXN);
      if (w.n < 2) {
        fprintf(stderr, "--c: expected 2..32 gains c1,c2,...\n");
        return 2;
      }
    } else if (!strcmp(a, "--gamma"))
      w.gamma = atof(v);
    else if (!strcmp(a, "--L-theta"))
      w.L = atof(v);
    else if (!strcmp(a, "--theta-hat0"))
      w.theta_hat = atof(v);
    else if (!strcmp(a, "--setpoint"))
      w.setpoint = atof(v);
    else if (!strcmp(a, "--damping"))
      w.abs_damping = !strcmp(v, "v-abs-v");
    else if (!strcmp(a, "--deadline"))
      deadline = atof(v);
    else if (!strcmp(a, "--lease"))
      lease = atof(v);
    else if (!strcmp(a, "--count"))
      count = atoll(v);
    else if (!strcmp(a, "--readers"))
      readers = atoi(v);
    else {
      usage(argv[0]);
      return 2;
    }
  }
  if (domain < 0 || domain > 232 || !loop || strlen(loop) > 31 || !(period > 0)) {
    usage(argv[0]);
    return 2;
  }
  /* The emulator's readers request dds.deadline_factor x T (3 T), which Fast DDS rounds down to
   * the nanosecond (29999999 ns at T = 10 ms): offering exactly 3 T would not match. 2 T does. */
  if (deadline < 0) deadline = realtime ? 2.0 * period : 0.0;
  ncs_law_gains(&w);
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);

  if (!getenv("CYCLONEDDS_URI")) {
    dds_entity_t d = dds_create_domain((dds_domainid_t)domain, LOOPBACK_CONFIG);
    if (d < 0) {
      fprintf(stderr, "dds_create_domain: %s\n", dds_strretcode(d));
      return 1;
    }
  }
  dds_entity_t pp = dds_create_participant((dds_domainid_t)domain, NULL, NULL);
  if (pp < 0) {
    fprintf(stderr, "dds_create_participant: %s\n", dds_strretcode(pp));
    return 1;
  }

  char t_in[96], t_cmd[96], t_tel[96];
  const char* pre = ros2 ? "rt/" : "";
  snprintf(t_in, sizeof t_in, "%sncs/%s/measurement_q", pre, loop);
  snprintf(t_cmd, sizeof t_cmd, "%sncs/%s/command", pre, loop);
  snprintf(t_tel, sizeof t_tel, "%sncs/%s/telemetry", pre, loop);
  /* With --ros2-names the type names are the ROS 2 ones as well (docs/EXTERNAL.md). */
  dds_topic_descriptor_t d_in = ncs_msg_QuantizedSignal_desc, d_cmd = ncs_msg_Command_desc,
                         d_tel = ncs_msg_Telemetry_desc;
  if (ros2) {
    d_in.m_typename = "ncs::msg::dds_::QuantizedSignal_";
    d_cmd.m_typename = "ncs::msg::dds_::Command_";
    d_tel.m_typename = "ncs::msg::dds_::Telemetry_";
  }
  dds_entity_t tp_in = dds_create_topic(pp, &d_in, t_in, NULL, NULL);
  dds_entity_t tp_cmd = dds_create_topic(pp, &d_cmd, t_cmd, NULL, NULL);
  dds_entity_t tp_tel = dds_create_topic(pp, &d_tel, t_tel, NULL, NULL);
  if (tp_in < 0 || tp_cmd < 0 || tp_tel < 0) {
    fprintf(stderr, "dds_create_topic failed\n");
    return 1;
  }

  /* The QoS contract (docs/EXTERNAL.md). Writers: RELIABLE, lockstep KEEP_ALL / real time
   * KEEP_LAST 64, VOLATILE, deadline <= the readers' (real time 3 T), AUTOMATIC liveliness with a
   * lease <= 2 s, XCDR1. A writer with default QoS offers no deadline and an infinite lease and
   * never matches the emulator's real-time readers. */
  dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qos_t* wq = dds_create_qos();
  dds_qset_reliability(wq, DDS_RELIABILITY_RELIABLE, DDS_SECS(5));
  if (realtime)
    dds_qset_history(wq, DDS_HISTORY_KEEP_LAST, 64);
  else
    dds_qset_history(wq, DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_durability(wq, DDS_DURABILITY_VOLATILE);
  if (deadline > 0) dds_qset_deadline(wq, (dds_duration_t)(deadline * 1e9));
  dds_qset_liveliness(wq, DDS_LIVELINESS_AUTOMATIC, (dds_duration_t)(lease * 1e9));
  dds_qset_data_representation(wq, 1, &xcdr1);
  /* Reader: lockstep RELIABLE KEEP_ALL (every k, in order); real time BEST_EFFORT KEEP_LAST 1
   * (the latest sample). Requests no deadline and an infinite lease: matches any writer. */
  dds_qos_t* rq = dds_create_qos();
  if (realtime) {
    dds_qset_reliability(rq, DDS_RELIABILITY_BEST_EFFORT, 0);
    dds_qset_history(rq, DDS_HISTORY_KEEP_LAST, 1);
  } else {
    dds_qset_reliability(rq, DDS_RELIABILITY_RELIABLE, DDS_SECS(5));
    dds_qset_history(rq, DDS_HISTORY_KEEP_ALL, 0);
  }
  dds_qset_durability(rq, DDS_DURABILITY_VOLATILE);
  dds_qset_data_representation(rq, 1, &xcdr1);

  dds_entity_t rd = dds_create_reader(pp, tp_in, rq, NULL);
  dds_entity_t w_cmd = dds_create_writer(pp, tp_cmd, wq, NULL);
  dds_entity_t w_tel = telemetry ? dds_create_writer(pp, tp_tel, wq, NULL) : 0;
  dds_delete_qos(wq);
  dds_delete_qos(rq);
  if (rd < 0 || w_cmd < 0 || w_tel < 0) {
    fprintf(stderr, "dds_create_reader/writer failed\n");
    return 1;
  }

  dds_entity_t ws = dds_create_waitset(pp);
  dds_entity_t rc = dds_create_readcondition(rd, DDS_ANY_STATE);
  dds_waitset_attach(ws, rc, 0);
  fprintf(stderr, "cyclone controller: loop %s, domain %d, %s, waiting on %s\n", loop, domain,
          realtime ? "real time" : "lockstep", t_in);

  /* Publish only once the writers matched their readers (see the top of this file). */
  for (int waited = 0; !stop && waited < 2000; ++waited) {
    dds_publication_matched_status_t pc, pt;
    dds_get_publication_matched_status(w_cmd, &pc);
    pt.current_count = (uint32_t)readers;
    if (telemetry) dds_get_publication_matched_status(w_tel, &pt);
    if ((int)pc.current_count >= readers && (int)pt.current_count >= readers - 1) break;
    dds_sleepfor(DDS_MSECS(10));
  }

  unsigned long long expect_k = 0;
  long long handled = 0, last_k = -1;
  int have_prev = 0;
  double prev_t = 0.0;
  int code = 0;
  while (!stop && (count < 0 || handled < count)) {
    dds_waitset_wait(ws, NULL, 0, DDS_MSECS(100));
    void* samples[1] = {NULL};
    dds_sample_info_t info;
    while (!stop && (count < 0 || handled < count)) {
      int n = dds_take(rd, samples, &info, 1, 1);
      if (n <= 0) break;
      const ncs_msg_QuantizedSignal* q = samples[0];
      if (info.valid_data && strcmp(q->header.loop, loop) == 0 && (int)q->value._length == w.n) {
        const unsigned long long k = q->header.k;
        /* Lockstep: exactly the next k; real time: anything newer than the last. */
        int ok = realtime ? ((long long)k > last_k) : (k == expect_k);
        for (int i = 0; ok && i < w.n; ++i) ok = isfinite(q->value._buffer[i]);
        if (ok && isfinite(q->header.t)) {
          const long long t0 = monotonic_ns();
          double dt = period;
          if (realtime && have_prev) {
            dt = q->header.t - prev_t;
            if (dt < 0.0) dt = 0.0;
            if (dt > 10.0 * period) dt = 10.0 * period;
          }
          have_prev = 1;
          prev_t = q->header.t;
          struct step_out o;
          ncs_law_step(&w, q->value._buffer, dt, &o);
          if (!isfinite(o.v) || !isfinite(w.theta_hat)) {
            fprintf(stderr, "cyclone controller: non-finite control at k = %llu\n", k);
            code = 1;
            stop = 1;
          } else {
            ncs_msg_Command cmd;
            memset(&cmd, 0, sizeof cmd);
            cmd.header = q->header; /* loop, k, t, sensor stamp: carried through */
            cmd.header.send_stamp_ns = monotonic_ns();
            cmd.v = o.v;
            if (dds_write(w_cmd, &cmd) < 0) {
              fprintf(stderr, "dds_write command failed\n");
              code = 1;
              stop = 1;
            }
            if (telemetry) {
              ncs_msg_Telemetry tel;
              memset(&tel, 0, sizeof tel);
              tel.header = q->header;
              tel.theta_hat._buffer = &o.theta_used;
              tel.theta_hat._length = tel.theta_hat._maximum = 1;
              tel.z._buffer = o.z;
              tel.z._length = tel.z._maximum = (uint32_t)w.n;
              tel.alpha_n = o.alpha_n;
              tel.v = o.v;
              tel.Vq = o.V;
              tel.step_ns = (double)(monotonic_ns() - t0);
              tel.header.send_stamp_ns = monotonic_ns();
              if (dds_write(w_tel, &tel) < 0) {
                fprintf(stderr, "dds_write telemetry failed\n");
                code = 1;
                stop = 1;
              }
            }
            expect_k = k + 1;
            last_k = (long long)k;
            ++handled;
          }
        }
      }
      dds_return_loan(rd, samples, n);
    }
  }
  fprintf(stderr, "cyclone controller: %lld samples handled, theta_hat = %.17g\n", handled, w.theta_hat);
  /* Let reliable readers acknowledge the last samples before the participant goes. */
  dds_wait_for_acks(w_cmd, DDS_SECS(1));
  if (telemetry) dds_wait_for_acks(w_tel, DDS_SECS(1));
  dds_delete(pp);
  return code;
}
