#include "dds/topics.hpp"

namespace hfv::dds {

const std::vector<TopicInfo>& AllTopics() {
  static const std::vector<TopicInfo> all = {
      topics::kClock.info(),          topics::kMeasuredJs.info(),  topics::kMeasuredCp.info(),
      topics::kRawWrench.info(),      topics::kImage.info(),       topics::kGroundTruth.info(),
      topics::kSimStatus.info(),      topics::kFeatures.info(),    topics::kSpotTargets.info(),
      topics::kMeasuredCf.info(),     topics::kForceTare.info(),   topics::kServoCp.info(),
      topics::kControlStatus.info(),  topics::kServoJp.info(),     topics::kIkStatus.info(),
      topics::kDirective.info(),      topics::kTaskState.info(),   topics::kOperatingState.info(),
      topics::kLandmarkColours.info(), topics::kOperator.info(),   topics::kHeartbeat.info(),
  };
  return all;
}

const TopicInfo* FindTopic(std::string_view name) {
  for (const TopicInfo& t : AllTopics()) {
    if (name == t.name) return &t;
  }
  return nullptr;
}

}  // namespace hfv::dds
