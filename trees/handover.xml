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
            <MoveArm name="Rise to carry" target="carry_height" tolerance_m="0.03" height_m="0.3" />
            <ComputeHandoverPose name="Compute handover pose" />
            <Parallel name="Carry until taken" success_count="1" failure_count="1">
              <MoveArm name="Carry to the person" target="stored" pose="{/handover/pose}" speed_mps="0.5" tolerance_m="0.015" />
              <TakenHold name="Until you take hold" />
            </Parallel>
          </Sequence>
          <Fallback name="Hand over or put back">
            <HandOver name="Hand over" re_present="true" />
            <Sequence name="Present where they are now">
              <PersonMoved name="They moved" />
              <ComputeHandoverPose name="Where they are now" />
              <Parallel name="Carry again until taken" success_count="1" failure_count="1">
                <MoveArm name="Carry to where they are" target="stored" pose="{/handover/pose}" speed_mps="0.5" tolerance_m="0.015" />
                <TakenHold name="Until you take hold there" />
              </Parallel>
              <HandOver name="Hand over there" />
            </Sequence>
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
      <MakeWay name="Ask, don't freeze" />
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
        <SubTree ID="ExecuteGrasp" name="Execute grasp" _autoremap="true" />
      </Sequence>
      <Sequence name="Re-perceive and grasp">
        <Perceive name="Look again" />
        <RelocateTarget name="Find the target again" />
        <PlanGrasp name="Re-plan grasp" />
        <SubTree ID="ExecuteGrasp" name="Execute grasp again" _autoremap="true" />
      </Sequence>
    </Fallback>
  </BehaviorTree>
  <BehaviorTree ID="ExecuteGrasp">
    <Sequence name="Execute grasp">
      <CheckPlan name="Check the plan" />
      <Fallback name="Grasp or give up">
        <RetryUntilSuccessful name="Up to 3 attempts" num_attempts="3">
          <Sequence name="Attempt">
            <NextGrasp name="Next grasp" />
            <Fallback name="To the pre-grasp or fail">
              <Sequence name="To the pre-grasp">
                <Timeout name="Rise within 12 s" msec="12000">
                  <MoveArm name="Rise clear" target="rise" speed_mps="0.4" tolerance_m="0.03" height_m="0.3" stage="rise" />
                </Timeout>
                <Timeout name="Transit within 12 s" msec="12000">
                  <MoveArm name="Above the pre-grasp" target="transit" speed_mps="0.4" tolerance_m="0.03" height_m="0.3" stage="transit" joint_space="true" />
                </Timeout>
                <Timeout name="Pre-grasp within 12 s" msec="12000">
                  <MoveArm name="Pre-grasp" target="pregrasp" speed_mps="0.4" tolerance_m="0.01" stage="pregrasp" />
                </Timeout>
                <Timeout name="Hand open within 12 s" msec="12000">
                  <GripperStopped name="Hand open" />
                </Timeout>
              </Sequence>
              <ForceFailure name="Failed on the way">
                <NoteFailure name="Note the failure" />
              </ForceFailure>
            </Fallback>
            <Fallback name="Grasp or clear away">
              <Sequence name="Grasp and verify">
                <SettleAndTare name="Settle and tare" settle_s="0.5" />
                <Timeout name="Approach within 12 s" msec="12000">
                  <MoveArm name="Approach" target="grasp" speed_mps="0.1" tolerance_m="0.006" stage="approach" />
                </Timeout>
                <CloseGripper name="Close" force_n="40" />
                <CheckGrip name="Check the grip" />
                <Timeout name="Lift within 12 s" msec="12000">
                  <Parallel name="Lift, keeping the grip" success_count="1" failure_count="1">
                    <KeepGrip name="Keep the grip" />
                    <MoveArm name="Lift to weigh" target="grasp" dz="0.1" speed_mps="0.15" tolerance_m="0.02" stage="lift" />
                  </Parallel>
                </Timeout>
                <Weigh name="Weigh" settle_s="0.3" weigh_s="0.3" />
                <CheckWeight name="Check the weight" />
              </Sequence>
              <ForceFailure name="Failed at the object">
                <Sequence name="Clear away">
                  <NoteFailure name="Note the failure" />
                  <Fallback name="Put down if carrying">
                    <NothingToPutDown name="Nothing to put down?" />
                    <Timeout name="Lower within 12 s" msec="12000">
                      <Sequence name="Lower and set down">
                        <MoveArm name="Lower" target="grasp" dz="0.015" speed_mps="0.05" tolerance_m="1" touch_n="3" />
                        <MoveArm name="Put it down" target="grasp" dz="-0.005" speed_mps="0.01" tolerance_m="1" touch_n="3" />
                      </Sequence>
                    </Timeout>
                  </Fallback>
                  <OpenForGrasp name="Open" max_wait_s="2" />
                  <Timeout name="Back off within 12 s" msec="12000">
                    <MoveArm name="Back off" target="backoff" speed_mps="0.4" tolerance_m="1" />
                  </Timeout>
                </Sequence>
              </ForceFailure>
            </Fallback>
          </Sequence>
        </RetryUntilSuccessful>
        <GiveUp name="Give up" />
      </Fallback>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="PutBack">
    <Sequence name="Put back">
      <MoveArm name="Rise to carry back" target="carry_height" tolerance_m="0.03" height_m="0.3" />
      <MoveArm name="Over the spot" target="over_spot" tolerance_m="0.03" height_m="0.3" joint_space="true" />
      <MoveArm name="Above the spot" target="above_grasp" dz="0.1" tolerance_m="0.015" />
      <MoveArm name="Lower to the spot" target="above_grasp" dz="0.015" speed_mps="0.15" tolerance_m="0.015" />
      <MoveArm name="Set down" target="above_grasp" dz="-0.005" speed_mps="0.01" tolerance_m="0.015" touch_n="3" />
      <OpenGripper name="Let go" />
      <MoveArm name="Withdraw" target="withdraw" speed_mps="0.15" tolerance_m="0.015" />
      <MoveArm name="Lift clear" target="lift_clear" speed_mps="0.3" tolerance_m="0.03" height_m="0.3" />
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
      <inout_port name="status" type="SafetyStatus" default="{/safety/status}">what the guard found, for the console</inout_port>
      <MetadataFields>
        <Metadata description="caps the TCP speed by ISO/TS 15066's separation from the person to every link; always SUCCESS" />
      </MetadataFields>
    </Condition>
    <Condition ID="MakeWay">
      <input_port name="ask_after_s" type="double" default="3">seconds held before asking</input_port>
      <input_port name="ask_every_s" type="double" default="8">seconds between asks</input_port>
      <input_port name="give_up_after_s" type="double" default="30">seconds held in all before giving up</input_port>
      <inout_port name="status" type="SafetyStatus" default="{/safety/status}">what the guard found, for the console</inout_port>
      <MetadataFields>
        <Metadata description="asks the person to step back while they hold the arm's motion; FAILURE (task failed, said why) once held for give_up_after_s" />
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
      <input_port name="max_turns" type="int" default="3">replies and checks before giving up</input_port>
      <input_port name="timeout_s" type="double" default="8">seconds to wait for an answer</input_port>
      <input_port name="reprompts" type="int" default="1">times to ask again after silence</input_port>
      <input_port name="check_below" type="double" default="0.9">a request heard with less confidence is checked: did you say ...?</input_port>
      <input_port name="objects" type="list[DetectedObject]" default="{/perception/objects}">the objects on the table</input_port>
      <output_port name="stop_requested" type="bool" default="{/safety/stop_requested}">a spoken stop</output_port>
      <output_port name="turns" type="list[Turn]" default="{/dialogue/turns}">every turn, for the run record</output_port>
      <inout_port name="heard" type="Heard" default="{/dialogue/heard}">the last utterance</inout_port>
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
    <Action ID="CheckPlan">
      <input_port name="plan" type="GraspPlan" default="{/grasp/plan}" />
      <input_port name="target" type="DetectedObject" default="{/task/target}" />
      <output_port name="attempts" type="list[GraspAttempt]" default="{/grasp/attempts}">every attempt, for the run record</output_port>
      <output_port name="needs_reperceive" type="bool" default="{/grasp/needs_reperceive}">cleared: no fresh look asked for yet</output_port>
      <output_port name="active" type="Grasp" default="{/grasp/active}">cleared: nothing held</output_port>
      <output_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</output_port>
      <output_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</output_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="starts executing the grasp plan: SUCCESS when it has grasps" />
      </MetadataFields>
    </Action>
    <Action ID="NextGrasp">
      <input_port name="plan" type="GraspPlan" default="{/grasp/plan}" />
      <inout_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</inout_port>
      <output_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</output_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <output_port name="attempts" type="list[GraspAttempt]" default="{/grasp/attempts}">every attempt, for the run record</output_port>
      <MetadataFields>
        <Metadata description="takes the plan's next grasp and opens the hand to its opening; FAILURE when the plan has no more (or a device failed)" />
      </MetadataFields>
    </Action>
    <Action ID="GripperStopped">
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="waits until the fingers stop moving" />
      </MetadataFields>
    </Action>
    <Action ID="SettleAndTare">
      <input_port name="settle_s" type="double" default="0.5">seconds to settle</input_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="lets the arm settle, then tares the wrist F/T sensor" />
      </MetadataFields>
    </Action>
    <Action ID="CloseGripper">
      <input_port name="force_n" type="double" default="40">grasp force, N, for a grasp that sets none</input_port>
      <input_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</input_port>
      <inout_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</inout_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="closes the hand on the grasp being tried; SUCCESS once the fingers stop" />
      </MetadataFields>
    </Action>
    <Condition ID="CheckGrip">
      <input_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</input_port>
      <input_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</input_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="SUCCESS when the closed fingers grip something (neither nothing nor air)" />
      </MetadataFields>
    </Condition>
    <Action ID="KeepGrip">
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="RUNNING while the fingers hold something, FAILURE once it slipped out" />
      </MetadataFields>
    </Action>
    <Action ID="Weigh">
      <input_port name="settle_s" type="double" default="0.3">seconds for the load to settle</input_port>
      <input_port name="weigh_s" type="double" default="0.3">seconds of samples to average</input_port>
      <inout_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</inout_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <MetadataFields>
        <Metadata description="weighs the load with the wrist F/T sensor" />
      </MetadataFields>
    </Action>
    <Condition ID="CheckWeight">
      <input_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</input_port>
      <inout_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</inout_port>
      <output_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</output_port>
      <output_port name="attempts" type="list[GraspAttempt]" default="{/grasp/attempts}">every attempt, for the run record</output_port>
      <output_port name="active" type="Grasp" default="{/grasp/active}">the grasp that holds it</output_port>
      <MetadataFields>
        <Metadata description="SUCCESS when the load weighs what the target may and the grip holds: the grasp becomes the active one" />
      </MetadataFields>
    </Condition>
    <Action ID="NoteFailure">
      <input_port name="stage" type="StageReport" default="{/grasp/stage}">the stage that failed, and why</input_port>
      <input_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</input_port>
      <inout_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</inout_port>
      <output_port name="attempts" type="list[GraspAttempt]" default="{/grasp/attempts}">every attempt, for the run record</output_port>
      <MetadataFields>
        <Metadata description="records the failed attempt and stops the arm; FAILURE when a device failed" />
      </MetadataFields>
    </Action>
    <Condition ID="NothingToPutDown">
      <input_port name="stage" type="StageReport" default="{/grasp/stage}">the attempt's stage, and why it failed</input_port>
      <input_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</input_port>
      <MetadataFields>
        <Metadata description="SUCCESS unless the hand still carries the object after a failed lift" />
      </MetadataFields>
    </Condition>
    <Action ID="OpenForGrasp">
      <input_port name="max_wait_s" type="double" default="2">seconds to wait at most</input_port>
      <input_port name="candidate" type="Grasp" default="{/grasp/candidate}">the grasp being tried</input_port>
      <MetadataFields>
        <Metadata description="opens the hand to the opening of the grasp being tried" />
      </MetadataFields>
    </Action>
    <Action ID="GiveUp">
      <input_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</input_port>
      <output_port name="needs_reperceive" type="bool" default="{/grasp/needs_reperceive}">the plan's grasps failed: look again</output_port>
      <MetadataFields>
        <Metadata description="FAILURE after the attempts, asking for a fresh look (unless a device failed)" />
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
      <input_port name="target" type="std::string">above_grasp: the TCP pose of the grasp that holds the object (/grasp/active), raised by dz metres; stored: the TCP pose stored at a blackboard key (pose_key; port pose in a tree file); home: the arm's home posture (joint space); rise: straight up to height_m from where the TCP is, before a transit; no motion when no transit is needed or the TCP is clear already (at most 2 cm lower); transit: above the pre-grasp of the grasp being tried (/grasp/candidate) at height_m, in its orientation; no motion when the TCP is near the pre-grasp already or the pre-grasp is at height_m or higher; pregrasp: the pre-grasp pose of the grasp being tried (/grasp/candidate); grasp: the TCP pose of the grasp being tried (/grasp/candidate), raised by dz metres; backoff: back from where the TCP is along the approach of the grasp being tried (/grasp/candidate), by its approach distance; withdraw: back from where the TCP is along the approach of the grasp that held the object (/grasp/active), by its approach distance: the open hand leaves the object it put down the way it came; lift_clear: straight up to height_m from where the TCP is; no motion when the TCP is clear already (at most 2 cm lower); carry_height: straight up from where the TCP is to the carrying height: the held object (/grasp/active) 5 cm above every other object seen (/perception/objects but /task/target), and at least height_m; no motion when the TCP is that high already (at most 2 cm lower); over_spot: above the spot the held object was taken from (/grasp/active), at the carrying height (see carry_height), in the grasp's orientation</input_port>
      <input_port name="dz" type="double" default="0">above_grasp: how far above the grasp, m</input_port>
      <input_port name="pose" type="np.ndarray[4x4]">stored: the key of the pose</input_port>
      <input_port name="speed_mps" type="double">TCP speed (the arm's default if unset)</input_port>
      <input_port name="tolerance_m" type="double" default="0">how near the target a stopped motion counts as arrived</input_port>
      <input_port name="height_m" type="double">rise, transit, lift_clear: the transit height; carry_height, over_spot: the least carrying height, m</input_port>
      <input_port name="touch_n" type="double">a guarded move: stop, as arrived, once the wrist F/T's force changed by this many newtons from its value at the start</input_port>
      <input_port name="stage" type="std::string">the grasp attempt's stage this motion is: it reports the stage, and why it failed, on /grasp/stage</input_port>
      <input_port name="joint_space" type="bool" default="false">plan the move in joint space: an IK posture whose straight joint path keeps the arm clear of itself and of the table, sent as a joint move capped at speed_mps (a Cartesian move leaves the posture on the way to the arm's own IK)</input_port>
      <MetadataFields>
        <Metadata description="moves the arm to a named target and watches the motion (no motion when the target needs none)" />
      </MetadataFields>
    </Action>
    <Action ID="ComputeHandoverPose">
      <output_port name="pose" type="np.ndarray[4x4]" default="{/handover/pose}" />
      <input_port name="grasp" type="Grasp" default="{/grasp/active}">the grasp that holds it</input_port>
      <input_port name="target" type="DetectedObject" default="{/task/target}" />
      <MetadataFields>
        <Metadata description="where to present the object: within the person's comfortable reach, between waist and chest, clear of their body" />
      </MetadataFields>
    </Action>
    <Action ID="TakenHold">
      <input_port name="pull_n" type="double" default="3">load change that is a hold (N)</input_port>
      <input_port name="sustain_s" type="double" default="0.1">for this long</input_port>
      <input_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</input_port>
      <MetadataFields>
        <Metadata description="RUNNING until the person takes hold of the held object (their hand at it, the wrist load away from its weight); beside a carry it stops the arm there" />
      </MetadataFields>
    </Action>
    <Action ID="HandOver">
      <input_port name="take_timeout_s" type="double" default="10">seconds to wait for the pull</input_port>
      <input_port name="re_present" type="bool" default="false">end (reason moved) when the person moved to where a new presentation reaches them</input_port>
      <output_port name="result" type="HandoverResult" default="{/handover/result}" />
      <output_port name="outcome" type="str" default="{/task/outcome}">not_taken on a timeout</output_port>
      <input_port name="execution" type="GraspExecution" default="{/grasp/execution}">the attempt under way and what its steps measured</input_port>
      <input_port name="grasp" type="Grasp" default="{/grasp/active}">the grasp that holds it</input_port>
      <input_port name="target" type="DetectedObject" default="{/task/target}" />
      <MetadataFields>
        <Metadata description="presents the object and releases it only on the person's pull" />
      </MetadataFields>
    </Action>
    <Condition ID="PersonMoved">
      <input_port name="result" type="HandoverResult" default="{/handover/result}" />
      <MetadataFields>
        <Metadata description="SUCCESS when the last presentation ended because the person moved to where a new one reaches them" />
      </MetadataFields>
    </Condition>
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
