/* A foreign reader of the emulator's plant states in C with Eclipse Cyclone DDS
 * (docs/EXTERNAL.md): subscribes to ncs/<loop>/state (PlantState) and prints one CSV row per
 * sample, "k,t,x1,...,xn", until --count samples arrived or --timeout seconds passed (exit 1
 * when nothing arrived). --ros2-names: the topic rt/ncs/<loop>/state and the type
 * ncs::msg::dds_::PlantState_ (what a ROS 2 node sees as /ncs/<loop>/state, ncs/msg/PlantState).
 * Loopback only unless CYCLONEDDS_URI is set (the same configuration as controller.c). */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dds/dds.h"
#include "ncs.h"
#include "loopback.h"

int main(int argc, char** argv) {
  int domain = -1, ros2 = 0;
  const char* loop = NULL;
  long count = 10;
  double timeout = 30.0;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--ros2-names"))
      ros2 = 1;
    else if (i + 1 < argc && !strcmp(argv[i], "--domain"))
      domain = atoi(argv[++i]);
    else if (i + 1 < argc && !strcmp(argv[i], "--loop"))
      loop = argv[++i];
    else if (i + 1 < argc && !strcmp(argv[i], "--count"))
      count = atol(argv[++i]);
    else if (i + 1 < argc && !strcmp(argv[i], "--timeout"))
      timeout = atof(argv[++i]);
    else {
      fprintf(stderr, "usage: %s --domain N --loop NAME [--count K] [--timeout S] [--ros2-names]\n", argv[0]);
      return 2;
    }
  }
  if (domain < 0 || domain > 232 || !loop) {
    fprintf(stderr, "usage: %s --domain N --loop NAME [--count K] [--timeout S] [--ros2-names]\n", argv[0]);
    return 2;
  }
  if (!getenv("CYCLONEDDS_URI") && dds_create_domain((dds_domainid_t)domain, LOOPBACK_CONFIG) < 0) return 1;
  dds_entity_t pp = dds_create_participant((dds_domainid_t)domain, NULL, NULL);
  if (pp < 0) return 1;
  char name[96];
  snprintf(name, sizeof name, "%sncs/%s/state", ros2 ? "rt/" : "", loop);
  dds_topic_descriptor_t desc = ncs_msg_PlantState_desc;
  if (ros2) desc.m_typename = "ncs::msg::dds_::PlantState_";
  dds_entity_t tp = dds_create_topic(pp, &desc, name, NULL, NULL);
  /* Matches the emulator's writers (no deadline requested, infinite liveliness lease, XCDR1) and
   * is BEST_EFFORT: an observer must not take part in the lockstep flow control. A RELIABLE
   * reader of a lockstep run is waited for by the KEEP_ALL writers: one that stops taking (or
   * leaves without the writer noticing) stalls the loop once 256 samples are unacknowledged. */
  dds_qos_t* q = dds_create_qos();
  dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_reliability(q, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(q, DDS_HISTORY_KEEP_LAST, 64);
  dds_qset_data_representation(q, 1, &xcdr1);
  dds_entity_t rd = dds_create_reader(pp, tp, q, NULL);
  dds_delete_qos(q);
  if (tp < 0 || rd < 0) return 1;
  dds_entity_t ws = dds_create_waitset(pp);
  dds_waitset_attach(ws, dds_create_readcondition(rd, DDS_ANY_STATE), 0);
  fprintf(stderr, "cyclone reader: %s on domain %d, type %s\n", name, domain, desc.m_typename);
  long got = 0;
  const dds_time_t end = dds_time() + (dds_duration_t)(timeout * 1e9);
  while (got < count && dds_time() < end) {
    dds_waitset_wait(ws, NULL, 0, DDS_MSECS(100));
    void* s[1] = {NULL};
    dds_sample_info_t info;
    int n;
    while (got < count && (n = dds_take(rd, s, &info, 1, 1)) > 0) {
      if (info.valid_data) {
        const ncs_msg_PlantState* m = s[0];
        printf("%llu,%.17g", (unsigned long long)m->header.k, m->header.t);
        for (uint32_t i = 0; i < m->x._length; ++i) printf(",%.17g", m->x._buffer[i]);
        printf("\n");
        ++got;
      }
      dds_return_loan(rd, s, n);
    }
  }
  fflush(stdout);
  dds_delete(pp);
  if (got < count) fprintf(stderr, "cyclone reader: timeout: %ld of %ld samples within %g s\n", got, count, timeout);
  fprintf(stderr, "cyclone reader: %ld samples\n", got);
  return got > 0 ? 0 : 1;
}
