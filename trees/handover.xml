<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="PickAndHandOver">
  <BehaviorTree ID="PickAndHandOver">
    <ReactiveSequence name="Pick and hand over">
      <SubTree ID="Safety" _autoremap="true" />
      <Fallback name="Task or explain">
        <Sequence name="Task">
          <Perceive name="Perceive the table" />
          <SubTree ID="Dialogue" _autoremap="true" />
          <CommitTarget name="Commit target" />
          <SubTree ID="Grasp" _autoremap="true" />
          <Sequence name="Carry">
            <MoveArm name="Lift" target="above_grasp" dz="0.1" tolerance_m="0.015" />
            <ComputeHandoverPose name="Compute handover pose" />
            <MoveArm name="Carry to the person" target="stored" pose="{/handover/pose}" speed_mps="0.5" tolerance_m="0.015" />
          </Sequence>
          <Fallback name="Hand over or put back">
            <HandOver name="Hand over" />
            <SubTree ID="PutBack" _autoremap="true" />
          </Fallback>
          <MoveArm name="Retreat home" target="home" />
          <Say name="Report" compose="report" />
        </Sequence>
        <SubTree ID="ExplainAndRecover" _autoremap="true" />
      </Fallback>
    </ReactiveSequence>
  </BehaviorTree>
  <BehaviorTree ID="Safety">
    <ReactiveSequence name="Safety">
      <EmergencyStop name="Emergency stop clear" />
      <ContactForceLimit name="Contact force within limit" />
      <SpeedAndSeparation name="Speed and separation" />
    </ReactiveSequence>
  </BehaviorTree>
  <BehaviorTree ID="Dialogue">
    <Sequence name="Dialogue">
      <Listen name="Listen" prompt="What would you like me to bring you?" />
      <Understand name="Understand" />
      <Clarify name="Clarify" />
      <Confirm name="Confirm" />
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Grasp">
    <Fallback name="Grasp">
      <Sequence name="Plan and grasp">
        <PlanGrasp name="Plan grasp" />
        <ExecuteGrasp name="Execute grasp" />
      </Sequence>
      <Sequence name="Re-perceive and grasp">
        <Perceive name="Look again" />
        <RelocateTarget name="Find the target again" />
        <PlanGrasp name="Re-plan grasp" />
        <ExecuteGrasp name="Execute grasp again" />
      </Sequence>
    </Fallback>
  </BehaviorTree>
  <BehaviorTree ID="PutBack">
    <Sequence name="Put back">
      <MoveArm name="Above the spot" target="above_grasp" dz="0.1" tolerance_m="0.015" />
      <MoveArm name="Set down" target="above_grasp" dz="0.005" speed_mps="0.15" tolerance_m="0.015" />
      <OpenGripper name="Let go" />
      <MoveArm name="Lift away" target="above_grasp" dz="0.1" tolerance_m="0.015" />
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="ExplainAndRecover">
    <Sequence name="Explain and recover">
      <Say name="Explain" compose="explanation" />
      <Fallback name="Put down if holding">
        <Sequence name="Put down what is held">
          <HoldingSomething name="Holding something?" />
          <SubTree ID="PutBack" name="Put it back" _autoremap="true" />
        </Sequence>
        <AlwaysSuccess name="Hands empty" />
      </Fallback>
      <MoveArm name="Home" target="home" />
      <AlwaysFailure name="Task failed" />
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Condition ID="EmergencyStop">
      <inout_port name="estop" type="str" default="{/safety/estop}">why it was pressed</inout_port>
      <input_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</input_port>
      <inout_port name="status" type="SafetyStatus" default="{/safety/status}">what the guard found, for the console</inout_port>
      <MetadataFields>
        <Metadata description="FAILURE while the emergency stop is pressed (console, scenario, a spoken stop)" />
      </MetadataFields>
    </Condition>
    <Condition ID="ContactForceLimit">
      <inout_port name="status" type="SafetyStatus" default="{/safety/status}">what the guard found, for the console</inout_port>
      <MetadataFields>
        <Metadata description="FAILURE (arm stopped) once the contact force exceeds the profile's limit" />
      </MetadataFields>
    </Condition>
    <Condition ID="SpeedAndSeparation">
      <input_port name="presenting" type="bool" default="{/safety/presenting}">the arm presents an object: slow, not stopped, near the person</input_port>
      <inout_port name="status" type="SafetyStatus" default="{/safety/status}">what the guard found, for the console</inout_port>
      <MetadataFields>
        <Metadata description="caps the TCP speed by the person's distance (ISO/TS 15066); always SUCCESS" />
      </MetadataFields>
    </Condition>
    <Action ID="Perceive">
      <input_port name="timeout_s" type="double" default="5">seconds to wait for the pipeline</input_port>
      <input_port name="capture_in_worker" type="bool" default="false">capture in the worker thread (cameras usable from any thread)</input_port>
      <output_port name="objects" type="list[DetectedObject]" default="{/perception/objects}" />
      <output_port name="stamp" type="float" default="{/perception/stamp}">the frame's stamp, s</output_port>
      <MetadataFields>
        <Metadata description="takes a frame from the table camera and finds the objects on the table" />
      </MetadataFields>
    </Action>
    <Action ID="Listen">
      <input_port name="prompt" type="std::string">what to say first</input_port>
      <input_port name="timeout_s" type="double" default="8">seconds to wait for an answer</input_port>
      <input_port name="reprompts" type="int" default="1">times to ask again after silence</input_port>
      <input_port name="reprompt" type="std::string" default="Sorry, I didn't hear you. What would you like me to bring?">what to say after silence</input_port>
      <input_port name="silence_outcome" type="std::string" default="declined">the task's outcome when nothing is said</input_port>
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}">the objects on the table</input_port>
      <output_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</output_port>
      <output_port name="turns" type="list[Turn]" default="{/dialogue/turns}">every turn, for the run record</output_port>
      <output_port name="heard" type="Heard" default="{/dialogue/heard}">the last utterance</output_port>
      <output_port name="parse" type="Parse" default="{/dialogue/parse}">what the last utterance means</output_port>
      <output_port name="context" type="DialogueContext" default="{/dialogue/context}">what was said before</output_port>
      <output_port name="resolution" type="Resolution" default="{/dialogue/resolution}">which object was meant</output_port>
      <output_port name="target" type="Target" default="{/dialogue/target}">the object agreed on</output_port>
      <output_port name="outcome" type="str" default="{/task/outcome}">declined, not_found or failed</output_port>
      <MetadataFields>
        <Metadata description="listens for one utterance (after saying prompt); re-prompts on silence" />
      </MetadataFields>
    </Action>
    <Action ID="Understand">
      <input_port name="max_turns" type="int" default="3">replies before giving up</input_port>
      <input_port name="timeout_s" type="double" default="8">seconds to wait for an answer</input_port>
      <input_port name="reprompts" type="int" default="1">times to ask again after silence</input_port>
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}">the objects on the table</input_port>
      <output_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</output_port>
      <output_port name="turns" type="list[Turn]" default="{/dialogue/turns}">every turn, for the run record</output_port>
      <output_port name="heard" type="Heard" default="{/dialogue/heard}">the last utterance</output_port>
      <inout_port name="parse" type="Parse" default="{/dialogue/parse}">what the last utterance means</inout_port>
      <output_port name="context" type="DialogueContext" default="{/dialogue/context}">what was said before</output_port>
      <output_port name="resolution" type="Resolution" default="{/dialogue/resolution}">which object was meant</output_port>
      <output_port name="target" type="Target" default="{/dialogue/target}">the object agreed on</output_port>
      <output_port name="outcome" type="str" default="{/task/outcome}">declined, not_found or failed</output_port>
      <MetadataFields>
        <Metadata description="turns the last utterance into a target; replies to anything else" />
      </MetadataFields>
    </Action>
    <Action ID="Clarify">
      <input_port name="max_attempts" type="int" default="2">questions before giving up</input_port>
      <input_port name="timeout_s" type="double" default="8">seconds to wait for an answer</input_port>
      <input_port name="reprompts" type="int" default="1">times to ask again after silence</input_port>
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}">the objects on the table</input_port>
      <output_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</output_port>
      <output_port name="turns" type="list[Turn]" default="{/dialogue/turns}">every turn, for the run record</output_port>
      <output_port name="heard" type="Heard" default="{/dialogue/heard}">the last utterance</output_port>
      <output_port name="parse" type="Parse" default="{/dialogue/parse}">what the last utterance means</output_port>
      <output_port name="context" type="DialogueContext" default="{/dialogue/context}">what was said before</output_port>
      <inout_port name="resolution" type="Resolution" default="{/dialogue/resolution}">which object was meant</inout_port>
      <inout_port name="target" type="Target" default="{/dialogue/target}">the object agreed on</inout_port>
      <output_port name="outcome" type="str" default="{/task/outcome}">declined, not_found or failed</output_port>
      <MetadataFields>
        <Metadata description="asks which one until the answer picks one object" />
      </MetadataFields>
    </Action>
    <Action ID="Confirm">
      <input_port name="reasks" type="int" default="1">times to ask again after silence</input_port>
      <input_port name="max_unclear" type="int" default="2">unclear answers before taking it as no</input_port>
      <input_port name="timeout_s" type="double" default="8">seconds to wait for an answer</input_port>
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}">the objects on the table</input_port>
      <output_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</output_port>
      <output_port name="turns" type="list[Turn]" default="{/dialogue/turns}">every turn, for the run record</output_port>
      <output_port name="heard" type="Heard" default="{/dialogue/heard}">the last utterance</output_port>
      <output_port name="parse" type="Parse" default="{/dialogue/parse}">what the last utterance means</output_port>
      <output_port name="context" type="DialogueContext" default="{/dialogue/context}">what was said before</output_port>
      <output_port name="resolution" type="Resolution" default="{/dialogue/resolution}">which object was meant</output_port>
      <inout_port name="target" type="Target" default="{/dialogue/target}">the object agreed on</inout_port>
      <output_port name="outcome" type="str" default="{/task/outcome}">declined, not_found or failed</output_port>
      <MetadataFields>
        <Metadata description="asks for consent: SUCCESS only on a yes" />
      </MetadataFields>
    </Action>
    <Action ID="Say">
      <input_port name="text" type="std::string">a sentence</input_port>
      <input_port name="text_key" type="str">a blackboard key holding the sentence</input_port>
      <input_port name="compose" type="std::string">report: the task's closing sentence, by /task/outcome; explanation: why the task failed, from /task/outcome and /grasp/attempts</input_port>
      <input_port name="wait" type="bool" default="true">wait until it is said</input_port>
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}">the objects on the table</input_port>
      <output_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</output_port>
      <output_port name="turns" type="list[Turn]" default="{/dialogue/turns}">every turn, for the run record</output_port>
      <output_port name="heard" type="Heard" default="{/dialogue/heard}">the last utterance</output_port>
      <output_port name="parse" type="Parse" default="{/dialogue/parse}">what the last utterance means</output_port>
      <output_port name="context" type="DialogueContext" default="{/dialogue/context}">what was said before</output_port>
      <output_port name="resolution" type="Resolution" default="{/dialogue/resolution}">which object was meant</output_port>
      <output_port name="target" type="Target" default="{/dialogue/target}">the object agreed on</output_port>
      <output_port name="outcome" type="str" default="{/task/outcome}">declined, not_found or failed</output_port>
      <MetadataFields>
        <Metadata description="says text, the string at text_key, or what the composer compose makes" />
      </MetadataFields>
    </Action>
    <Action ID="CommitTarget">
      <input_port name="confirmed" type="Target" default="{/dialogue/target}">the object agreed on</input_port>
      <output_port name="target" type="DetectedObject" default="{/task/target}" />
      <MetadataFields>
        <Metadata description="the confirmed object becomes the task's target" />
      </MetadataFields>
    </Action>
    <Action ID="PlanGrasp">
      <input_port name="planner" type="std::string" default="antipodal">the planner (antipodal | naive)</input_port>
      <input_port name="table_z" type="double" default="0">the table top's height, m</input_port>
      <input_port name="target" type="DetectedObject" default="{/task/target}" />
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}" />
      <output_port name="plan" type="GraspPlan" default="{/grasp/plan}" />
      <MetadataFields>
        <Metadata description="plans grasps of the target among the other objects" />
      </MetadataFields>
    </Action>
    <Action ID="ExecuteGrasp">
      <input_port name="force_n" type="double" default="40">grasp force, N</input_port>
      <input_port name="max_attempts" type="int" default="3">grasps to try</input_port>
      <input_port name="lift_m" type="double" default="0.1">lift to weigh, m</input_port>
      <input_port name="move_speed_mps" type="double" default="0.4" />
      <input_port name="approach_speed_mps" type="double" default="0.1" />
      <input_port name="lift_speed_mps" type="double" default="0.15" />
      <input_port name="transit_height_m" type="double" default="0.3" />
      <input_port name="settle_s" type="double" default="0.5" />
      <input_port name="weigh_settle_s" type="double" default="0.3" />
      <input_port name="weigh_s" type="double" default="0.3" />
      <input_port name="state_timeout_s" type="double" default="12" />
      <input_port name="plan" type="GraspPlan" default="{/grasp/plan}" />
      <input_port name="target" type="DetectedObject" default="{/task/target}" />
      <output_port name="attempts" type="list[GraspAttempt]" default="{/grasp/attempts}" />
      <output_port name="needs_reperceive" type="bool" default="{/grasp/needs_reperceive}" />
      <output_port name="active" type="Grasp" default="{/grasp/active}">the grasp that holds it</output_port>
      <MetadataFields>
        <Metadata description="executes the plan's grasps in rank order until one holds, verified by weight" />
      </MetadataFields>
    </Action>
    <Action ID="RelocateTarget">
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}" />
      <inout_port name="target" type="DetectedObject" default="{/task/target}" />
      <MetadataFields>
        <Metadata description="after a fresh look, the target is the nearest detection of its kind and colour" />
      </MetadataFields>
    </Action>
    <Action ID="MoveArm">
      <input_port name="target" type="std::string">above_grasp: the TCP pose of the grasp that holds the object (/grasp/active), raised by dz metres; stored: the TCP pose stored at a blackboard key (pose_key; port pose in a tree file); home: the arm's home posture (joint space)</input_port>
      <input_port name="dz" type="double" default="0">above_grasp: how far above the grasp, m</input_port>
      <input_port name="pose" type="np.ndarray[4x4]">stored: the key of the pose</input_port>
      <input_port name="speed_mps" type="double">TCP speed (the arm's default if unset)</input_port>
      <input_port name="tolerance_m" type="double" default="0">how near the target a stopped motion counts as arrived</input_port>
      <MetadataFields>
        <Metadata description="moves the arm to a named target and watches the motion" />
      </MetadataFields>
    </Action>
    <Action ID="ComputeHandoverPose">
      <output_port name="pose" type="np.ndarray[4x4]" default="{/handover/pose}" />
      <MetadataFields>
        <Metadata description="where to present the object: in front of the person, outside the intimate zone" />
      </MetadataFields>
    </Action>
    <Action ID="HandOver">
      <input_port name="take_timeout_s" type="double" default="10">seconds to wait for the pull</input_port>
      <output_port name="result" type="HandoverResult" default="{/handover/result}" />
      <output_port name="outcome" type="str" default="{/task/outcome}">not_taken on a timeout</output_port>
      <output_port name="presenting" type="bool" default="{/safety/presenting}" />
      <MetadataFields>
        <Metadata description="presents the object and releases it only on the person's pull" />
      </MetadataFields>
    </Action>
    <Action ID="OpenGripper">
      <MetadataFields>
        <Metadata description="opens the gripper" />
      </MetadataFields>
    </Action>
    <Condition ID="HoldingSomething">
      <MetadataFields>
        <Metadata description="SUCCESS when the gripper holds an object" />
      </MetadataFields>
    </Condition>
  </TreeNodesModel>
</root>
