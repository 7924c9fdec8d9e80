"""An independent MAVLink implementation (MAVSDK 4.x native binding) accepts the SITL as PX4."""

import asyncio

import pytest

mavsdk = pytest.importorskip("mavsdk.asyncio")


@pytest.mark.realtime
async def test_mavsdk_discovers_arms_starts_offboard_and_sees_a_climb(sitl_endpoint):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import AttitudeRate, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    port = sitl_endpoint.config.ports()["offboard_remote"]
    config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=10)
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

        async def position():
            while True:  # MAVSDK reports NaN until the first LOCAL_POSITION_NED arrives
                pv = await telemetry.position_velocity_ned()
                if pv.position.down_m == pv.position.down_m:
                    return pv
                await asyncio.sleep(0.05)

        start = await asyncio.wait_for(position(), 5)
        await action.arm()
        await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.6))
        await asyncio.sleep(1.5)  # PX4 wants > 1 s of setpoints before OFFBOARD
        await offboard.start()
        await asyncio.sleep(2.0)
        end = await asyncio.wait_for(position(), 5)
        assert end.position.down_m < start.position.down_m - 0.5  # climbed
        vehicle = sitl_endpoint.vehicle
        assert vehicle.offboard and vehicle.armed
