# Copyright 2026 thermal_piml_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The serving floor: a server that only answers, under the estimator node's name.

It offers ``/thermal_estimator/predict_temperatures`` and answers every request at once
with a fixed 830-node state (no validation, no model), publishes ``~/thermal_state`` at
10 Hz and a ``requests`` counter on ``/diagnostics``, which is what the load test reads.
Measuring it with ``python -m thermal_piml_ros.node.load_test --no-start-node ...`` gives
the latency of rclpy and the DDS round trip alone on this machine, the floor under any
figure of the real node. Not part of the package; a measurement aid.

Run: ``python scripts/serving_floor_server.py [--executor single|multi]``; stop with Ctrl-C.
"""
import argparse
import array

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.executors import SingleThreadedExecutor
from thermal_piml_interfaces.msg import ThermalState
from thermal_piml_interfaces.srv import PredictTemperatures

from thermal_piml_ros.node.load_test import service_qos

N_DENSE = 830
N_SURFACES = 11


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    p.add_argument('--executor', choices=('single', 'multi'), default='single')
    p.add_argument('--threads', type=int, default=8, help='threads of the multi executor')
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node('thermal_estimator')
    state = array.array('d', [290.0] * N_DENSE)
    per_surface = array.array('d', [290.0] * N_SURFACES)
    names = [f's{i}' for i in range(N_SURFACES)]
    served = [0]

    def answer(request, response):
        served[0] += 1
        response.success = True
        response.message = 'ok'
        response.model = 'persistence'
        response.surface_names = names
        response.temperatures_k = state
        response.surface_min_k = per_surface
        response.surface_max_k = per_surface
        response.surface_mean_k = per_surface
        return response

    def publish_state():
        state_pub.publish(ThermalState(temperatures_k=state))

    def publish_diagnostics():
        status = DiagnosticStatus(name='serving_floor',
                                  values=[KeyValue(key='requests', value=str(served[0]))])
        diag_pub.publish(DiagnosticArray(status=[status]))

    node.create_service(PredictTemperatures, '~/predict_temperatures', answer,
                        qos_profile=service_qos())
    state_pub = node.create_publisher(ThermalState, '~/thermal_state', 10)
    diag_pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
    node.create_timer(0.1, publish_state)
    node.create_timer(1.0, publish_diagnostics)
    executor = (MultiThreadedExecutor(num_threads=args.threads) if args.executor == 'multi'
                else SingleThreadedExecutor())
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
