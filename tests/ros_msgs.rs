//! The generated messages carry ROS's MD5 sums (those roscpp, rospy and rosbag compute from the same
//! definitions), so Baxter, rostopic and rosbag accept them; a message survives encoding; and bags use
//! the same types, sums and definitions.

use rosrust::Message;
use simtwin::ros::msgs::{baxter_core_msgs, geometry_msgs, sensor_msgs, std_msgs};

#[test]
fn md5_sums_match_ros() {
    let cases = [
        (
            baxter_core_msgs::JointCommand::msg_type(),
            baxter_core_msgs::JointCommand::md5sum(),
            "19bfec8434dd568ab3c633d187c36f2e",
        ),
        (
            baxter_core_msgs::EndpointState::msg_type(),
            baxter_core_msgs::EndpointState::md5sum(),
            "44bea01d596ff699fa1447bec34167ac",
        ),
        (
            baxter_core_msgs::EndEffectorCommand::msg_type(),
            baxter_core_msgs::EndEffectorCommand::md5sum(),
            "c003234e90416f2ca02ac7837c42cbb7",
        ),
        (
            baxter_core_msgs::EndEffectorState::msg_type(),
            baxter_core_msgs::EndEffectorState::md5sum(),
            "ade777f069d738595bc19e246b8ec7a0",
        ),
        (sensor_msgs::JointState::msg_type(), sensor_msgs::JointState::md5sum(), "3066dcd76a6cfaef579bd0f34173e9fd"),
        (std_msgs::Header::msg_type(), std_msgs::Header::md5sum(), "2176decaecbce78abc3b96ef049fabed"),
        (std_msgs::Float64::msg_type(), std_msgs::Float64::md5sum(), "fdb28210bfa9d7c91146260178d9a584"),
        (geometry_msgs::Pose::msg_type(), geometry_msgs::Pose::md5sum(), "e45d45a5a1ce597b249e23fb30fc871f"),
        (geometry_msgs::Twist::msg_type(), geometry_msgs::Twist::md5sum(), "9f195f881246fdfa2798d1d3eebca84a"),
        (geometry_msgs::Wrench::msg_type(), geometry_msgs::Wrench::md5sum(), "4f539cf138b23283b520fd271b567936"),
    ];
    for (ty, got, want) in cases {
        assert_eq!(got, want, "{ty}: MD5 {got}, ROS has {want}");
    }
}

#[test]
fn joint_command_round_trips_in_ros_wire_format() {
    use rosrust::RosMsg;
    let m =
        baxter_core_msgs::JointCommand { mode: 1, command: vec![0.5, -1.25], names: vec!["right_s0".into(), "right_e1".into()] };
    // `encode_vec` frames the message with its length, as on the wire; a bag stores the payload only.
    let framed = m.encode_vec().unwrap();
    assert_eq!(&framed[..4], &(framed.len() as u32 - 4).to_le_bytes());
    let payload = &framed[4..];
    // int32 mode, then float64[] (length, values), then string[] (length, each length-prefixed).
    assert_eq!(&payload[..4], &1i32.to_le_bytes());
    assert_eq!(&payload[4..8], &2u32.to_le_bytes());
    assert_eq!(&payload[8..16], &0.5f64.to_le_bytes());
    assert_eq!(payload.len(), 4 + 4 + 16 + 4 + (4 + 8) + (4 + 8));
    let back = baxter_core_msgs::JointCommand::decode(std::io::Cursor::new(payload)).unwrap();
    assert_eq!(back, m);
    assert_eq!(baxter_core_msgs::JointCommand::decode_slice(&framed).unwrap(), m);
}

/// Bags hold the bridge's own types: the type names a bag's connection records are the generator's,
/// the definitions carry the nested types, and a payload is the wire format without its length prefix.
#[test]
fn bags_and_the_bridge_share_one_definition() {
    use simtwin::io::rosmsg::RosMessage;
    fn same<M: RosMessage + Message>() {
        assert_eq!(<M as RosMessage>::TYPE, <M as Message>::msg_type());
    }
    same::<baxter_core_msgs::JointCommand>();
    same::<baxter_core_msgs::EndpointState>();
    same::<baxter_core_msgs::EndEffectorCommand>();
    same::<baxter_core_msgs::EndEffectorState>();
    same::<sensor_msgs::JointState>();
    same::<std_msgs::Float64>();
    same::<std_msgs::Bool>();
    assert!(<baxter_core_msgs::EndpointState as RosMessage>::definition().contains("MSG: geometry_msgs/Wrench"));
    let m = sensor_msgs::JointState { name: vec!["right_s0".into()], position: vec![0.25], ..Default::default() };
    use rosrust::RosMsg;
    assert_eq!(RosMessage::encode(&m), m.encode_vec().unwrap()[4..].to_vec());
    assert_eq!(simtwin::io::rosmsg::decode::<sensor_msgs::JointState>(&RosMessage::encode(&m)).unwrap(), m);
}
