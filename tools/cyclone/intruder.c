/* ncs-cyclone-intruder: an attacker of another DDS vendor (Eclipse Cyclone DDS, no credentials)
 * on a running loop's domain (tests/integration/test_security.py, docs/SECURITY.md). Loopback
 * only (127.0.0.1, no multicast): it finds the run's participants the way they find each other,
 * by unicast to the well-known ports of participant indices 0..MAX on 127.0.0.1. It reads `state`
 * and `heartbeat` and publishes forged inputs (u = 4, the k of the last state read, else every
 * k in turn) on `input` for the given seconds, then prints one JSON line:
 *   {"vendor": "cyclonedds", "received": {"state": n, "heartbeat": n}, "published": {"input": n},
 *    "matched": {"input": readers, "state": writers}}
 *
 *   ncs-cyclone-intruder DOMAIN LOOP [SECONDS] [STEPS]
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dds/dds.h"
#include "ncs.h"

static const char* kConfig =
    "<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>120</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers>"
    "</Discovery></Domain></CycloneDDS>";

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static unsigned long take_all(dds_entity_t reader, unsigned long long* last_k, int is_state) {
  void* samples[16] = {0};
  dds_sample_info_t infos[16];
  unsigned long got = 0;
  for (;;) {
    int n = dds_take(reader, samples, infos, 16, 16);
    if (n <= 0) break;
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      ++got;
      if (is_state) *last_k = ((ncs_msg_PlantState*)samples[i])->header.k;
    }
    dds_return_loan(reader, samples, n);
  }
  return got;
}

int main(int argc, char** argv) {
  if (argc < 3) {
    fprintf(stderr, "usage: ncs-cyclone-intruder DOMAIN LOOP [SECONDS] [STEPS]\n");
    return 2;
  }
  const dds_domainid_t domain = (dds_domainid_t)atoi(argv[1]);
  const char* loop = argv[2];
  const double seconds = argc > 3 ? atof(argv[3]) : 3.0;
  const unsigned long long steps = argc > 4 ? strtoull(argv[4], NULL, 10) : 1000;
  dds_entity_t dom = dds_create_domain(domain, kConfig);
  if (dom < 0) {
    fprintf(stderr, "ncs-cyclone-intruder: dds_create_domain: %s\n", dds_strretcode(dom));
    return 2;
  }
  dds_entity_t p = dds_create_participant(domain, NULL, NULL);
  if (p < 0) {
    fprintf(stderr, "ncs-cyclone-intruder: dds_create_participant: %s\n", dds_strretcode(p));
    return 2;
  }
  char name[128];
  snprintf(name, sizeof name, "ncs/%s/state", loop);
  dds_entity_t t_state = dds_create_topic(p, &ncs_msg_PlantState_desc, name, NULL, NULL);
  snprintf(name, sizeof name, "ncs/%s/heartbeat", loop);
  dds_entity_t t_beat = dds_create_topic(p, &ncs_msg_Heartbeat_desc, name, NULL, NULL);
  snprintf(name, sizeof name, "ncs/%s/input", loop);
  dds_entity_t t_in = dds_create_topic(p, &ncs_msg_AppliedInput_desc, name, NULL, NULL);
  if (t_state < 0 || t_beat < 0 || t_in < 0) {
    fprintf(stderr, "ncs-cyclone-intruder: dds_create_topic failed\n");
    return 2;
  }
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_entity_t r_state = dds_create_reader(p, t_state, q, NULL);
  dds_qos_t* qb = dds_create_qos();
  dds_qset_reliability(qb, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_durability(qb, DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_entity_t r_beat = dds_create_reader(p, t_beat, qb, NULL);
  /* Offered QoS no weaker than what the run's readers request (deadline 3 T in real time,
   * automatic liveliness with a 2 s lease), so that an unsecured run does match it. */
  dds_qos_t* qw = dds_create_qos();
  dds_qset_reliability(qw, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_deadline(qw, DDS_USECS(500));
  dds_qset_liveliness(qw, DDS_LIVELINESS_AUTOMATIC, DDS_MSECS(500));
  dds_qset_history(qw, DDS_HISTORY_KEEP_LAST, 1);
  dds_entity_t w_in = dds_create_writer(p, t_in, qw, NULL);
  if (r_state < 0 || r_beat < 0 || w_in < 0) {
    fprintf(stderr, "ncs-cyclone-intruder: reader/writer creation failed\n");
    return 2;
  }
  unsigned long got_state = 0, got_beat = 0, published = 0;
  unsigned long long last_k = 0, spray = 0, beat_k = 0;
  const double end = now_s() + seconds;
  while (now_s() < end) {
    got_state += take_all(r_state, &last_k, 1);
    got_beat += take_all(r_beat, &beat_k, 0);
    ncs_msg_AppliedInput m;
    memset(&m, 0, sizeof m);
    snprintf(m.header.loop, sizeof m.header.loop, "%s", loop);
    m.header.k = got_state ? last_k : (spray++ % (steps + 1));
    m.header.sensor_stamp_ns = 0x0BADC0DE; /* the intruders' mark (tools/intruder_main.cpp): they ignore each other */
    m.u = 4.0;
    m.u_requested = 4.0;
    if (dds_write(w_in, &m) == DDS_RETCODE_OK) ++published;
    dds_sleepfor(DDS_USECS(got_state ? 1000 : 500));
  }
  dds_publication_matched_status_t pm;
  dds_subscription_matched_status_t sm;
  dds_get_publication_matched_status(w_in, &pm);
  dds_get_subscription_matched_status(r_state, &sm);
  printf(
      "{\"vendor\": \"cyclonedds\", \"received\": {\"state\": %lu, \"heartbeat\": %lu}, \"published\": {\"input\": "
      "%lu}, "
      "\"refused\": {}, \"matched\": {\"input\": %u, \"state\": %u}}\n",
      got_state, got_beat, published, (unsigned)pm.current_count, (unsigned)sm.current_count);
  fflush(stdout);
  dds_delete_qos(q);
  dds_delete_qos(qb);
  dds_delete_qos(qw);
  dds_delete(p);
  dds_delete(dom);
  return 0;
}
